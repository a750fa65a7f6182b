"""The tolerance study against plain Monte Carlo loops over the single-design functions."""

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

import bifac3_model as bm
from bifac3_model.errors import InvalidInputError
from bifac3_model.studies import tolerance_study

P = bm.PROTOTYPE
DEG = np.pi / 180
# the study: radii +-0.1 mm, angle corrections +-0.5 deg, k +-5 % (standard deviations)
TOL = {"r_e": 1e-4, "r_i": 1e-4, "r_c": 1e-4, "c_e": 0.5 * DEG, "c_c": 0.5 * DEG, "k": 0.05 * P.identified.k}
POINTS = [dict(mode=m, L=0.88 * P.geometry.L_f, supply_pressure=75e3) for m in ("tension", "compression_a",
                                                                                  "compression_b")]


def _one(s, i):
    g = bm.Geometry(s["r_e"][i], s["r_i"][i], s["r_c"][i], s["L_fe"][i], s["L_fc"][i])
    return g, bm.IdentifiedParameters(s["k"][i], s["c_m"][i], s["c_e"][i], s["c_c"][i])


@pytest.fixture(scope="module")
def study():
    return tolerance_study(P.geometry, P.identified, P.supply, samples=10_000, tolerances=TOL, points=POINTS, seed=3)


def test_the_force_percentiles_are_those_of_a_plain_loop_over_the_drawn_actuators(study):
    """10 000 prototypes: the force at each point, computed one actuator at a time by identified_force,
    gives the study's mean, standard deviation and percentiles."""
    s = study.samples
    for point, result in zip(POINTS, study.points, strict=True):
        p = bm.modes.mode_pressures(point["mode"], point["supply_pressure"])
        F = np.array([float(bm.identified_force(point["L"], *p, *_one(s, i))) for i in range(10_000)])
        assert result.valid == 10_000
        assert_allclose([result.force.mean, result.force.std], [F.mean(), F.std(ddof=1)], rtol=1e-12)
        assert_allclose([result.force.p05, result.force.p50, result.force.p95], np.percentile(F, [5, 50, 95]),
                        rtol=1e-12)


def test_the_drawn_actuators_follow_the_tolerances(study):
    s = study.samples
    for name, sd in TOL.items():
        nominal = getattr(P.geometry, name, None) if name.startswith("r_") else getattr(P.identified, name)
        assert abs(s[name].mean() - nominal) < 4 * sd / 100  # 4 standard errors of a mean of 10 000
        assert abs(s[name].std() / sd - 1) < 0.04  # the standard error of a standard deviation is 0.7 %
    assert np.all(s["L_fe"] == P.geometry.L_fe) and np.all(s["c_m"] == P.identified.c_m)  # no tolerance: nominal


def test_the_t99_percentiles_are_those_of_a_plain_monte_carlo_loop_of_step_responses(study):
    """An independent plain Monte Carlo loop (its own 400 draws, one step_response each) gives the study's
    t99 median and 5-95 % spread within its sampling error; and the study's t99 of its first drawn
    actuators are their step_response's to 0.1 ms."""
    rng = np.random.default_rng(99)
    for point, result in zip(POINTS, study.points, strict=True):
        t99 = []
        for _ in range(400):
            g = bm.Geometry(*(getattr(P.geometry, n) + rng.normal(0, TOL.get(n, 0.0))
                              for n in ("r_e", "r_i", "r_c", "L_fe", "L_fc")))
            k = bm.IdentifiedParameters(*(getattr(P.identified, n) + rng.normal(0, TOL.get(n, 0.0))
                                          for n in ("k", "c_m", "c_e", "c_c")))
            t99.append(bm.step_response(g, k, P.supply, mode=point["mode"], supply_pressure=point["supply_pressure"],
                                        L=point["L"]).t99)
        t99 = np.array(t99)
        sd = t99.std(ddof=1)
        se_median = 1.2533 * sd / np.sqrt(t99.size)
        assert abs(result.t99.p50 - np.median(t99)) < 4 * se_median
        assert abs(result.t99.std / sd - 1) < 4 * 0.036  # standard error of a standard deviation of 400 draws
        assert abs((result.t99.p95 - result.t99.p05) - np.subtract(*np.percentile(t99, [95, 5]))) < 8 * se_median
    s = study.samples
    for i in range(5):
        one = bm.step_response(*_one(s, i), P.supply, mode="tension", supply_pressure=75e3, L=POINTS[0]["L"])
        from bifac3_model.supply.batch_steps import isometric_steps

        batch = isometric_steps(*_one(s, i), P.supply, mode="tension", supply_pressure=75e3, L=POINTS[0]["L"])
        assert abs(batch.t99[0] - one.t99) < 1e-4


def test_requirements_give_the_probability_of_meeting_them_and_invalid_actuators_are_counted():
    """Fibres +-2 mm at a point 1 mm short of the nominal fibre length: the actuators whose fibres came out
    shorter than L cannot reach it and are left out (counted); the probability of the nominal actuator's
    pull within 1.01 times its t99 is the fraction of the others that do both, from a plain loop."""
    L = P.geometry.L_f - 1e-3
    F_nominal = float(bm.identified_force(L, 0.0, 50e3, 50e3, P.geometry, P.identified))
    t_nominal = bm.step_response(P.geometry, P.identified, P.supply, mode="tension", supply_pressure=50e3, L=L).t99
    point = dict(mode="tension", L=L, supply_pressure=50e3, force_at_least=F_nominal, t99_at_most=1.01 * t_nominal)
    r = tolerance_study(P.geometry, P.identified, P.supply, samples=400, tolerances={"L_fe": 2e-3, "L_fc": 2e-3},
                        points=[point], seed=5)
    s = r.samples
    reach = np.minimum(s["L_fe"], s["L_fc"]) >= L
    assert r.points[0].valid == int(reach.sum()) < 400
    ok = []
    for i in np.flatnonzero(reach):
        g, k = _one(s, i)
        F = float(bm.identified_force(L, 0.0, 50e3, 50e3, g, k))
        t99 = bm.step_response(g, k, P.supply, mode="tension", supply_pressure=50e3, L=L).t99
        ok.append(abs(F) >= F_nominal and t99 <= 1.01 * t_nominal)
    assert r.points[0].p_meets == pytest.approx(np.mean(ok), abs=1e-12)
    assert 0 < r.points[0].p_meets < 1


def test_a_covariance_draws_the_identified_parameters_jointly():
    names = ["k", "c_e"]
    cov = np.array([[400.0**2, 0.8 * 400.0 * 0.01], [0.8 * 400.0 * 0.01, 0.01**2]])
    r = tolerance_study(P.geometry, P.identified, P.supply, samples=20_000, tolerances={"r_e": 1e-4},
                        points=POINTS[:1], covariance=(names, cov), seed=1)
    drawn = np.column_stack([r.samples[n] for n in names])
    assert_allclose(np.cov(drawn.T), cov, rtol=0.05)
    assert_allclose(np.corrcoef(drawn.T)[0, 1], 0.8, atol=0.01)


@pytest.mark.parametrize("changes, field", [
    ({"tolerances": {"r_x": 1e-4}}, "tolerances"),
    ({"tolerances": {"r_e": -1e-4}}, "tolerances.r_e"),
    ({"tolerances": {"k": float("nan")}}, "tolerances.k"),
    ({"samples": 1}, "samples"),
    ({"samples": 2.5}, "samples"),
    ({"points": []}, "points"),
    ({"points": [dict(mode="sideways", L=0.08, supply_pressure=1e5)]}, "mode"),
    ({"points": [dict(mode="tension", L=-0.08, supply_pressure=1e5)]}, "L"),
    ({"covariance": (["k", "r_e"], np.eye(2))}, "covariance"),
    ({"covariance": (["k", "c_e"], np.array([[1.0, 2.0], [2.0, 1.0]]))}, "covariance"),
    ({"covariance": (["k", "k"], np.diag([1e4, 1e6]))}, "covariance.names"),  # which row would be k's?
    # k from the covariance and from a tolerance: one of them would be silently unused
    ({"covariance": (["k"], np.array([[1e4]])), "tolerances": {"k": 1000.0}}, "tolerances.k"),
])
def test_bad_studies_name_the_field(changes, field):
    args = dict(samples=10, tolerances=TOL, points=POINTS[:1]) | changes
    with pytest.raises(InvalidInputError) as err:
        tolerance_study(P.geometry, P.identified, P.supply, **args)
    assert err.value.argument == field


def test_the_supply_is_the_studys():
    """A supply with half the conductances: every t99 twice as long (the port flow is proportional to C)."""
    half = replace(P.supply, conductance_c=P.supply.conductance_c / 2, conductance_i=P.supply.conductance_i / 2,
                   conductance_e=P.supply.conductance_e / 2)
    a = tolerance_study(P.geometry, P.identified, P.supply, samples=50, tolerances={}, points=POINTS[:1])
    b = tolerance_study(P.geometry, P.identified, half, samples=50, tolerances={}, points=POINTS[:1])
    t99 = a.points[0].t99  # no tolerances: 50 copies of the nominal actuator (the std of equal values is 0 up to
    assert t99.p05 == t99.p95 and t99.std <= 1e-15 * t99.mean  # the rounding of their mean)
    assert b.points[0].t99.p50 == pytest.approx(2 * a.points[0].t99.p50, rel=1e-6)


def test_the_stroke_is_the_tensile_stroke_of_each_drawn_actuator(study):
    """The stroke's distribution at each pressure: each drawn actuator's tensile stroke (the range of L
    ending at L_f where the tension force is positive) found here by brentq on the single-design force."""
    from scipy.optimize import brentq

    from bifac3_model.design.detailed import tensile_strokes
    from bifac3_model.model.geometry import GeometryBatch
    from bifac3_model.studies.tolerance import ParameterBatch

    s = study.samples
    rng = np.random.default_rng(0)
    pick = rng.choice(10_000, 150, replace=False)
    g = GeometryBatch(*(s[n][pick] for n in ("r_e", "r_i", "r_c", "L_fe", "L_fc")))
    k = ParameterBatch(*(s[n][pick] for n in ("k", "c_m", "c_e", "c_c")))
    got = tensile_strokes(g, 75e3, k)
    for j, i in enumerate(pick):
        geometry, params = _one(s, i)
        L_f = min(geometry.L_fe, geometry.L_fc)

        def F(L, geometry=geometry, params=params):
            return float(bm.identified_force(L, 0.0, 75e3, 75e3, geometry, params))

        # the force is positive at L_f and falls below zero once, within the prototype's range
        L0 = brentq(F, 0.5 * L_f, L_f, xtol=1e-14)
        assert got[j] == pytest.approx(L_f - L0, abs=1e-10)
    whole = tensile_strokes(GeometryBatch(*(s[n] for n in ("r_e", "r_i", "r_c", "L_fe", "L_fc"))), 75e3,
                            ParameterBatch(*(s[n] for n in ("k", "c_m", "c_e", "c_c"))))
    for result in study.points:
        assert_allclose([result.stroke.mean, result.stroke.p05, result.stroke.p50, result.stroke.p95],
                        [whole.mean(), *np.percentile(whole, [5, 50, 95])], rtol=1e-12)
    assert 0.015 < study.points[0].stroke.p50 < 0.02  # about 17 mm for the prototype at 75 kPa


def test_a_requirement_is_met_only_by_a_force_in_the_modes_direction():
    """At L = 0.61 L_f tension pushes (about -950 N) and at 0.95 L_f compression B pulls: neither meets a
    force requirement, however large the force."""
    points = [dict(mode="tension", L=0.61 * P.geometry.L_f, supply_pressure=75e3, force_at_least=50.0),
              dict(mode="compression_b", L=0.95 * P.geometry.L_f, supply_pressure=75e3, force_at_least=50.0),
              dict(mode="compression_a", L=0.8 * P.geometry.L_f, supply_pressure=75e3, force_at_least=50.0)]
    r = tolerance_study(P.geometry, P.identified, P.supply, samples=50, tolerances=TOL, points=points, seed=1)
    assert r.points[0].force.p95 < 0 and r.points[0].p_meets == 0.0
    assert r.points[1].force.p05 > 0 and r.points[1].p_meets == 0.0
    assert r.points[2].force.p95 < -50 and r.points[2].p_meets == 1.0


def test_actuators_outside_the_model_are_counted_not_fatal():
    """An angle tolerance of 10 rad draws corrections that straighten a loaded membrane's fibres: those
    actuators are left out and counted, with a note, instead of failing the study."""
    r = tolerance_study(P.geometry, P.identified, P.supply, samples=200, tolerances={"c_e": 10.0},
                        points=POINTS[:1], seed=2)
    c_e = r.samples["c_e"]
    phi_e = float(bm.model.geometry.inverse_sinc(POINTS[0]["L"] / P.geometry.L_fe))
    expected = int(np.sum((np.abs(c_e) < np.pi / 2) & (phi_e + c_e > 0)))
    assert r.points[0].valid == expected and 0 < expected < 200
    assert "left out" in r.points[0].notes[0]


def test_a_point_where_the_nominal_actuator_is_outside_the_model_is_refused_before_computing():
    with pytest.raises(bm.ModelDomainError) as e:
        tolerance_study(P.geometry, P.identified, P.supply, samples=20, tolerances={},
                        points=[dict(mode="compression_a", L=0.05 * P.geometry.L_f, supply_pressure=75e3)])
    assert e.value.argument == "points.0.L"


def test_the_models_warnings_at_a_point_are_noted_as_the_single_design_functions_give_them():
    """At L = 0.725 L_f in tension the loaded membranes' arcs pass a half circle for some drawn actuators: the
    note counts them as check_validity does one actuator at a time; the nominal actuator's step response
    warnings (compression A's central membrane reversed while it fills) are noted with their codes."""
    L = 0.725 * P.geometry.L_f
    points = [dict(mode="tension", L=L, supply_pressure=75e3), dict(mode="compression_a", L=L, supply_pressure=75e3)]
    r = tolerance_study(P.geometry, P.identified, P.supply, samples=300, tolerances=TOL, points=points, seed=5)
    s = r.samples
    flagged = sum(any(w.code == "phi_past_half_circle" for w in bm.check_validity(L, 0.0, 75e3, 75e3, *_one(s, i)))
                  for i in range(300))
    tension, compression = r.points
    noted = [n for n in tension.notes if n.startswith("phi_past_half_circle: ") and "drawn actuators" in n]
    assert 0 < flagged < 300 and len(noted) == 1 and noted[0].startswith(f"phi_past_half_circle: {flagged} of the 300 "
                                                                   "drawn actuators")
    for point, result in zip(points, r.points, strict=True):
        step = bm.step_response(P.geometry, P.identified, P.supply, **point)
        along = [n.split(":")[0] for n in result.notes if "step response" in n]
        assert along == [w.code for w in step.warnings]
    assert "pressure_reversal" in [n.split(":")[0] for n in compression.notes]
    # inside every assumption: no note
    quiet = tolerance_study(P.geometry, P.identified, P.supply, samples=50, tolerances={"k": 100.0},
                            points=[dict(mode="tension", L=0.88 * P.geometry.L_f, supply_pressure=75e3)])
    assert quiet.points[0].notes == ()
