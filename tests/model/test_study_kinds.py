"""The sensitivity, Pareto and valve-sizing studies against closed forms and independent computations:
Ishigami's Sobol indices, Morris's elementary effects of linear functions, the known fronts of ZDT1
and of a constrained problem, the designs' objectives recomputed with the single-design code, and the
sized valves put back through ``step_response``."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from bifac3_model.design.requirements import RapidRequirements
from bifac3_model.errors import InvalidInputError, ModelDomainError
from bifac3_model.model.forces import identified_force
from bifac3_model.model.geometry import Geometry
from bifac3_model.model.validity import check_validity
from bifac3_model.model.volumes import chamber_volumes
from bifac3_model.presets import PROTOTYPE_GEOMETRY as G
from bifac3_model.presets import PROTOTYPE_IDENTIFIED as K
from bifac3_model.presets import PROTOTYPE_SUPPLY as S
from bifac3_model.studies import LocalEngine
from bifac3_model.studies.pareto import OBJECTIVES, default_bounds, evaluate_designs, nsga2, pareto_study
from bifac3_model.studies.sensitivity import morris_screening, sensitivity_study, sobol_indices
from bifac3_model.studies.valves import valve_sizing
from bifac3_model.supply.flow import equivalent_orifice_diameter
from bifac3_model.supply.response import step_response

POINT = {"mode": "tension", "L": 0.88 * G.L_f, "supply_pressure": 75e3}


# --- sensitivity -------------------------------------------------------------------------------


def ishigami(X, a=7.0, b=0.1):
    return np.sin(X[:, 0]) + a * np.sin(X[:, 1]) ** 2 + b * X[:, 2] ** 4 * np.sin(X[:, 0])


def ishigami_indices(a=7.0, b=0.1):
    """Closed forms (Ishigami and Homma 1990; Sobol' and Levitan 1999) for x uniform on [-pi, pi]^3."""
    pi = math.pi
    V = a**2 / 8 + b * pi**4 / 5 + b**2 * pi**8 / 18 + 0.5
    V1 = 0.5 * (1 + b * pi**4 / 5) ** 2
    V2 = a**2 / 8
    VT3 = 8 * b**2 * pi**8 / 225
    return np.array([V1, V2, 0.0]) / V, np.array([V1 + VT3, V2, VT3]) / V


def test_sobol_indices_of_ishigami_match_the_closed_form():
    S1, ST = ishigami_indices()
    (got,), n = sobol_indices(ishigami, ["x1", "x2", "x3"], [[-math.pi, math.pi]] * 3, 2**13, seed=3)
    assert n == 2**13 * (3 + 2)
    assert np.max(np.abs(got["S1"] - S1)) < 0.03
    assert np.max(np.abs(got["ST"] - ST)) < 0.03
    # the 95 % intervals hold the exact values (a few half-widths of slack for the bootstrap's own noise)
    assert np.all(np.abs(got["ST"] - ST) <= 2 * got["ST_conf"] + 1e-3)
    assert np.all((got["S1_conf"] > 0) & (got["S1_conf"] < 0.05))


def test_morris_elementary_effects_of_a_linear_function_are_its_slopes_times_the_ranges():
    slopes = np.array([3.0, -0.5, 0.0])
    bounds = [[0.0, 2.0], [10.0, 14.0], [-1.0, 1.0]]
    (got,), n = morris_screening(lambda X: X @ slopes, ["a", "b", "c"], bounds, 20, seed=1)
    widths = np.array([b[1] - b[0] for b in bounds])
    assert n == 20 * 4
    assert np.allclose(got["mu_star"], np.abs(slopes) * widths, rtol=1e-12, atol=1e-12)
    assert np.allclose(got["mu"], slopes * widths, rtol=1e-12, atol=1e-12)
    assert np.allclose(got["sigma"], 0.0, atol=1e-9)


def test_sensitivity_study_of_k_and_c_m_gives_the_force_slopes_in_closed_form():
    # eq. (21) is linear in k and in c_m: F = ... + k (L - L_f + c_m); t99 does not depend on k
    bounds = {"k": [7000.0, 8600.0], "c_m": [0.004, 0.006]}
    r = sensitivity_study(G, K, S, method="morris", samples=6, bounds=bounds, points=[POINT], seed=2)
    force, t99 = r.outputs
    assert force.unit == "N" and t99.unit == "s"
    L = POINT["L"]
    # the elementary effect of k is taken at the trajectory's own c_m, and that of c_m at its own k; both
    # sit on Morris's 4-level grid, so the means over trajectories are bounded by the grid's extremes
    c_m_levels = np.linspace(0.004, 0.006, 4)
    k_levels = np.linspace(7000.0, 8600.0, 4)
    mu_k = (L - G.L_f + c_m_levels) * 1600.0
    mu_c = k_levels * 0.002
    assert mu_k.min() - 1e-9 <= force.values["mu"][0] <= mu_k.max() + 1e-9
    assert mu_c.min() - 1e-9 <= force.values["mu"][1] <= mu_c.max() + 1e-9
    assert abs(t99.values["mu_star"][0]) < 1e-6  # k does not move the isometric step's time
    # the force's elementary effect of k, recomputed at the nominal c_m from two force evaluations
    F = [identified_force(L, 0, 75e3, 75e3, G, replace(K, k=k)) for k in (7000.0, 8600.0)]
    assert float(F[1] - F[0]) == pytest.approx((L - G.L_f + K.c_m) * 1600.0, rel=1e-12)


def test_an_output_that_does_not_vary_has_no_sobol_indices_and_a_note():
    """t99 of an isometric step does not depend on k (eq. (21)'s elastic term does not enter the chambers'
    pressures): over k's box it differs between samples by rounding only, which Sobol's normalisation
    would make an index near 1. The force does depend on k: its index is the whole variance (k alone)."""
    r = sensitivity_study(G, K, S, method="sobol", samples=64, bounds={"k": [7000.0, 8600.0]}, points=[POINT],
                          seed=4)
    force, t99 = r.outputs
    assert np.all(t99.values["S1"] == 0) and np.all(t99.values["ST"] == 0)
    assert force.values["ST"][0] == pytest.approx(1.0, abs=0.05)
    still = [n for n in r.notes if "does not vary" in n]
    assert len(still) == 1 and still[0].startswith(f"{t99.output} does not vary") and still[0].endswith("indices are 0")
    # an output that varies by a part in a million is not rounding: indices as SALib gives them
    (varies,), _ = sobol_indices(lambda X: 1.0 + 1e-6 * X[:, 0], ["x"], [[0.0, 1.0]], 64, seed=1)
    assert varies["ST"][0] == pytest.approx(1.0, abs=0.05)


def test_a_sensitivity_study_says_what_it_is_doing_in_order():
    """Drawing the samples and the bootstrap run in SALib, which reports nothing: the study says when they
    start, between the chunks' own progress, which only goes forward."""
    calls = []
    sensitivity_study(G, K, S, method="morris", samples=8, bounds={"k": [7000.0, 8600.0]}, points=[POINT],
                      progress=lambda f, m: calls.append((f, m)))
    fractions = [f for f, _ in calls]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
    assert calls[0][1].startswith("drawing the samples") and any("bootstrap" in m for _, m in calls)
    assert any(m.startswith("chunk ") for _, m in calls)


def test_a_sensitivity_study_notes_the_models_warnings_over_its_box():
    """At L = 0.725 L_f in tension, c_c over [0.15, 0.3] rad puts some samples' central arcs past a half circle: the
    note counts them as check_validity does one sample at a time (SALib's samples drawn again with the
    study's seed); the nominal actuator's step warnings are noted with their codes."""
    from SALib.sample import sobol as sobol_sample

    L = 0.725 * G.L_f
    point = {"mode": "tension", "L": L, "supply_pressure": 75e3}
    bounds = {"c_c": [0.15, 0.3]}
    r = sensitivity_study(G, K, S, method="sobol", samples=32, bounds=bounds, points=[point], seed=6)
    X = sobol_sample.sample({"num_vars": 1, "names": ["c_c"], "bounds": [bounds["c_c"]]}, 32, calc_second_order=False,
                            seed=6)
    flagged = sum(any(w.code == "phi_past_half_circle" for w in check_validity(L, 0.0, 75e3, 75e3, G,
                                                                                  replace(K, c_c=float(c))))
                  for c in X[:, 0])
    assert 0 < flagged < X.shape[0] == r.evaluations
    label = "tension, L = 62.06 mm, 75 kPa"
    assert [n for n in r.notes if "drawn actuators" in n] == [
        n for n in r.notes if n.startswith(f"{label}: phi_past_half_circle: {flagged} of the {X.shape[0]} drawn")]
    assert len([n for n in r.notes if "drawn actuators" in n]) == 1
    step = step_response(G, K, S, **point)
    assert [n.split(": ")[1] for n in r.notes if "step response" in n] == [w.code for w in step.warnings]


def test_sensitivity_refuses_a_box_the_model_cannot_describe():
    with pytest.raises(ModelDomainError) as e:
        sensitivity_study(G, K, S, samples=8, bounds={"r_c": [0.05, 0.0605]}, points=[POINT])
    assert e.value.argument == "bounds.r_c"
    with pytest.raises(InvalidInputError) as e:
        sensitivity_study(G, K, S, samples=100, bounds={"k": [7000, 8000]}, points=[POINT])
    assert e.value.argument == "samples" and "power of 2" in str(e.value)
    with pytest.raises(ModelDomainError) as e:
        sensitivity_study(G, K, S, samples=8, bounds={"L_fe": [0.07, 0.09]}, points=[POINT])
    assert e.value.argument == "bounds.L_fe"


# --- Pareto ------------------------------------------------------------------------------------


def test_nsga2_reproduces_the_known_front_of_zdt1():
    def zdt1(X):
        f1 = X[:, 0]
        g = 1 + 9 * X[:, 1:].mean(axis=1)
        return np.column_stack([f1, g * (1 - np.sqrt(f1 / g))]), None

    X, F, n = nsga2(zdt1, [0.0] * 5, [1.0] * 5, n_obj=2, population=100, generations=200, seed=1)
    assert n == 100 * 200 and F.shape[0] >= 50
    assert np.max(np.abs(F[:, 1] - (1 - np.sqrt(F[:, 0])))) < 0.02  # on the front f2 = 1 - sqrt(f1)
    assert F[:, 0].min() < 0.01 and F[:, 0].max() > 0.99  # and along all of it


def test_nsga2_respects_constraints_on_a_problem_with_a_known_front():
    # minimise (x, y) over [0, 1]^2 subject to x + y >= 1: the front is the segment x + y = 1
    def f(X):
        return X.copy(), (1.0 - X[:, 0] - X[:, 1])[:, None]

    X, F, _ = nsga2(f, [0.0, 0.0], [1.0, 1.0], n_obj=2, n_constr=1, population=60, generations=300, seed=4)
    assert np.all(X.sum(axis=1) >= 1 - 1e-9)
    gap = X.sum(axis=1) - 1
    assert np.median(gap) < 0.002 and np.max(gap) < 0.03
    assert X[:, 0].min() < 0.02 and X[:, 0].max() > 0.98


REQ = RapidRequirements(tensile_force=1000.0, stroke=0.015, compressive_force=200.0, supply_pressure=300e3)


def test_design_objectives_equal_the_single_design_code():
    X = np.array([[0.06, 0.005, 0.01, 0.09, 4e-8], [0.045, 0.004, 0.012, 0.12, 9e-8]])
    values, G_ = evaluate_designs((X, REQ, K, S))
    for row, v in zip(X, values, strict=True):
        r_e, dr_e, dr_i, L_f, C = row
        g = Geometry(r_e, r_e - dr_e, r_e - dr_e - dr_i, L_f, L_f)
        L_max = REQ.max_reduced_length * L_f
        L_min = L_max - REQ.stroke
        L = np.linspace(L_min, L_max, 21)
        p = REQ.supply_pressure
        tension = identified_force(L, 0, p, p, g, K).min()
        push = (-identified_force(L, p, p, 0, g, K)).min()
        sized = replace(S, conductance_c=C, conductance_i=C, conductance_e=C)
        t99 = max(step_response(g, K, sized, mode=m, supply_pressure=p, L=x, n_samples=10).t99
                  for m in ("tension", "compression_a") for x in (L_min, L_max))
        # phi of the shortest length by bisection of sin(phi)/phi = L_min / L_f, then the bulge of eq. (6)
        lo, hi, x = 1e-9, math.pi, L_min / L_f
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if math.sin(mid) / mid > x else (lo, mid)
        phi = 0.5 * (lo + hi)
        D = 2 * (r_e + L_f * (1 - math.cos(phi)) / (2 * phi))
        V_t = chamber_volumes(L_min, g, S.dead_volumes)
        V_c = chamber_volumes(L_max, g, S.dead_volumes)
        air = p / (287.05 * 293.15) * (V_t[1] + V_t[2] + V_c[0] + V_c[1]) / 1.185
        want = {"outer_diameter": D, "length": L_max, "tensile_force": tension, "compressive_force": push,
                "t99": t99, "air_per_cycle": air}
        for j, name in enumerate(OBJECTIVES):
            assert v[j] == pytest.approx(want[name], rel=1e-9 if name != "t99" else 2e-3), name
    assert G_.shape[0] == 2


def test_pareto_front_is_feasible_non_dominated_and_reproducible():
    bounds = default_bounds(G, S)
    a = pareto_study(REQ, K, S, objectives=("outer_diameter", "t99"), bounds=bounds, population=24, generations=15,
                     seed=5)
    b = pareto_study(REQ, K, S, objectives=("outer_diameter", "t99"), bounds=bounds, population=24, generations=15,
                     seed=5)
    assert a.designs == b.designs and a.feasible >= 2
    X = np.array([[d["r_e"], d["r_e"] - d["r_i"], d["r_i"] - d["r_c"], d["L_fe"], d["C"]] for d in a.designs])
    values, G_ = evaluate_designs((X, REQ, K, S))
    assert np.all(G_ <= 0)  # every requirement and validity rule met
    F = values[:, [0, 4]]
    for i in range(len(F)):  # none dominated by another
        assert not np.any(np.all(F <= F[i], axis=1) & np.any(F < F[i], axis=1))
    assert all(d["tensile_force"] >= 1000 and d["compressive_force"] >= 200 for d in a.designs)


def test_a_front_pressed_against_a_bound_says_so():
    """The fastest designs want the largest port conductance: with C's upper bound at a quarter of the
    default, the front's C sits on it, and the note says so for exactly those designs (within 0.5 % of the
    range), naming the bound to widen; a bound no design touches gets no note."""
    bounds = dict(default_bounds(G, S)) | {"C": (3.86e-9, 1e-8)}
    r = pareto_study(REQ, K, S, objectives=("outer_diameter", "t99"), bounds=bounds, population=24, generations=15,
                     seed=5)
    lo, hi = bounds["C"]
    on = sum(d["C"] >= hi - 0.005 * (hi - lo) for d in r.designs)
    assert on >= 1
    assert [n for n in r.notes if n.startswith("C ")] == [
        f"C is at its upper bound (1e-08 m^3/(s Pa)) in {on} of the {len(r.designs)} front designs: the best "
        "trade-off may lie beyond it; widen bounds.C if the design allows"]
    d_e = [d["r_e"] - d["r_i"] for d in r.designs]
    lo, hi = bounds["dr_e"]
    touching = any(v <= lo + 0.005 * (hi - lo) or v >= hi - 0.005 * (hi - lo) for v in d_e)
    assert any(n.startswith("dr_e ") for n in r.notes) == touching


def test_pareto_refuses_bad_objectives_and_bounds():
    bounds = default_bounds(G, S)
    with pytest.raises(InvalidInputError) as e:
        pareto_study(REQ, K, S, objectives=("outer_diameter",), bounds=bounds)
    assert e.value.argument == "objectives"
    with pytest.raises(InvalidInputError) as e:
        pareto_study(REQ, K, S, objectives=("outer_diameter", "t99"), bounds={**bounds, "C": (1e-8, 1e-9)})
    assert e.value.argument == "bounds.C"


# --- valve sizing ------------------------------------------------------------------------------


def test_sized_valves_give_the_target_t99_through_step_response():
    targets = {"tension": 0.05, "compression_a": 0.2, "compression_b": 0.02}
    L = 0.88 * G.L_f
    r = valve_sizing(G, K, S, targets=targets, L=L, supply_pressure=75e3)
    for m in r.modes:
        C = dict(zip(("c", "i", "e"), S.conductances, strict=True)) | m.conductances
        sized = replace(S, conductance_c=C["c"], conductance_i=C["i"], conductance_e=C["e"])
        t99 = step_response(G, K, sized, mode=m.mode, supply_pressure=75e3, L=L).t99
        assert t99 == pytest.approx(targets[m.mode], rel=0.01)
        # the ports of the mode scale together; the others are left as they are
        assert set(m.ports) == {"tension": {"i", "e"}, "compression_a": {"c", "i"},
                                "compression_b": {"c", "i", "e"}}[m.mode]
        # in the isometric model t99 is exactly proportional to 1/C
        assert np.allclose(m.curve_t99 * m.curve_factor, m.t99_present, rtol=1e-4)
        assert m.factor == pytest.approx(m.t99_present / targets[m.mode], rel=1e-4)


def test_equivalent_orifice_diameter_of_the_ideal_choked_orifice():
    # choked isentropic flow of air through an area A: A P sqrt(1.4 / (R T)) (2 / 2.4)^3 = rho_N C P
    C = 1e-8  # 1 dm^3/(s bar)
    A = C * 1.185 / (math.sqrt(1.4 / (287.05 * 293.15)) * (2 / 2.4) ** 3)
    assert A == pytest.approx(5.02e-6, rel=1e-3)  # the usual rule of thumb: S [mm^2] = 5 C [dm^3/(s bar)]
    assert float(equivalent_orifice_diameter(C)) == pytest.approx(math.sqrt(4 * A / math.pi), rel=1e-12)


def test_valve_sizing_refuses_a_closed_port_and_a_bad_target():
    with pytest.raises(InvalidInputError) as e:
        valve_sizing(G, K, replace(S, conductance_c=0.0), targets={"compression_a": 0.1}, L=0.07, supply_pressure=1e5)
    assert e.value.argument == "supply"
    with pytest.raises(InvalidInputError) as e:
        valve_sizing(G, K, S, targets={"tension": -1}, L=0.07, supply_pressure=1e5)
    assert e.value.argument == "targets.tension"


def test_local_engine_keeps_the_order_and_reports_progress():
    seen = []
    assert LocalEngine().map(lambda x: x * x, [3, 1, 2], lambda j, n: seen.append((j, n))) == [9, 1, 4]
    assert seen == [(0, 3), (1, 3), (2, 3)]


def test_a_sensitivity_study_is_reproducible_confidence_intervals_included():
    bounds = {"r_e": [0.0648, 0.0668], "k": [7000.0, 8600.0]}
    a, b = (sensitivity_study(G, K, S, samples=64, bounds=bounds, points=[POINT], seed=0) for _ in range(2))
    for x, y in zip(a.outputs, b.outputs, strict=True):
        for key in x.values:
            assert np.array_equal(x.values[key], y.values[key]), key


def test_a_target_met_across_the_whole_span_says_so():
    r = valve_sizing(G, K, S, targets={"tension": 900.0, "compression_a": 1e-6}, L=0.075, supply_pressure=75e3)
    slow, fast = r.modes
    assert slow.factor is None and "smallest factor" in slow.note
    assert fast.factor is None and "not reached" in fast.note


def test_morris_needs_a_few_trajectories_and_sobol_warns_of_wide_intervals():
    with pytest.raises(InvalidInputError) as e:
        sensitivity_study(G, K, S, method="morris", samples=3, bounds={"k": [7000, 8600]}, points=[POINT])
    assert e.value.argument == "samples"
    r = sensitivity_study(G, K, S, samples=8, bounds={"k": [7000, 8600], "c_e": [0.1, 0.12]}, points=[POINT])
    assert r.notes and "too small" in r.notes[0]
