import numpy as np
import pytest
from numpy.testing import assert_allclose

import bifac3_model as bm

from .conftest import assert_error_names


def test_presets(client):
    presets = client.get("/api/v1/presets").json()
    proto = next(p for p in presets if p["name"] == "prototype")
    assert proto["geometry"] == {"r_e": 0.0658, "r_i": 0.0601, "r_c": 0.0501, "L_fe": 0.0856, "L_fc": 0.0856}
    assert proto["identified"]["k"] == 7800.0 and proto["identified"]["c_m"] == 0.005
    assert_allclose(np.degrees([proto["identified"]["c_e"], proto["identified"]["c_c"]]), [6.5, 13.0])
    assert set(proto["supply"]) >= {"conductance_c", "critical_pressure_ratio", "dead_volume_e", "polytropic_index"}
    assert client.get("/api/v1/presets/prototype").json() == proto
    assert_error_names(client.get("/api/v1/presets/nope"), "name", status=404)


def test_step_reproduces_table_1(client):
    times = {}
    for mode, x, t_paper in bm.TABLE_1:
        r = client.post("/api/v1/identified/step", json={"preset": "prototype", "mode": mode,
                                                         "supply_pressure": 75e3, "L": x * 0.0856})
        assert r.status_code == 200, r.text
        t99 = r.json()["t99"]
        assert abs(t99 / t_paper - 1) <= 0.05, (mode, x, t99)
        times.setdefault(mode, []).append(t99)
    for mode, ts in times.items():
        assert ts[0] > ts[1] > ts[2], (mode, ts)  # Table 1: response time falls with L/L_f


def test_step_arrays_and_explicit_parts(client):
    p = bm.PROTOTYPE
    body = {"geometry": p.geometry.as_dict(), "identified": p.identified.as_dict(), "supply": p.supply.as_dict(),
            "mode": "compression_a", "supply_pressure": 75e3, "L": 0.075, "n_samples": 501}
    out = client.post("/api/v1/identified/step", json=body).json()
    assert len(out["t"]) == len(out["F"]) == len(out["p_c"]) == 501
    ref = bm.step_response(p.geometry, p.identified, p.supply, mode="compression_a", supply_pressure=75e3, L=0.075)
    assert_allclose(out["t99"], ref.t99, rtol=1e-9)
    assert_allclose(out["F_final"], -np.pi * 0.0601**2 * 75e3 + 7800 * (0.075 - 0.0856 + 0.005), rtol=1e-12)


@pytest.mark.parametrize("mutate, field", [
    (lambda b: b.update(preset="unknown"), "preset"),
    (lambda b: b.update(mode="push"), "mode"),
    (lambda b: b.update(L=0.2), "L"),
    (lambda b: b.pop("preset"), "geometry"),
    (lambda b: b.update(supply_pressure="high"), "supply_pressure"),
])
def test_step_bad_input(client, mutate, field):
    body = {"preset": "prototype", "mode": "tension", "supply_pressure": 75e3, "L": 0.075}
    mutate(body)
    assert_error_names(client.post("/api/v1/identified/step", json=body), field)


REQ = {"tensile_force": 800.0, "stroke": 0.02, "compressive_force": 300.0, "supply_pressure": 4e5,
       "max_outer_diameter": 0.2, "max_length": 0.3}


@pytest.mark.parametrize("criterion", ["smallest_diameter", "shortest", "smallest_volume"])
def test_rapid_size_recommendation_verified_with_the_model(client, criterion):
    r = client.post("/api/v1/rapid/size", json=REQ | {"criterion": criterion})
    assert r.status_code == 200, r.text
    out = r.json()
    rec = out["recommendation"]
    g = bm.SimplifiedGeometry(r=rec["r"], L_f=rec["L_f"])
    L = np.linspace(rec["L_min"], rec["L_max"], 300)
    assert_allclose(rec["L_max"] - rec["L_min"], REQ["stroke"], rtol=1e-12)
    assert bm.simplified_force(L, 0, 4e5, 4e5, g).min() >= 800 * (1 - 1e-9)
    assert (-bm.simplified_force(L, 4e5, 4e5, 0, g)).min() >= 300 * (1 - 1e-9)
    assert rec["outer_diameter"] <= 0.2 and rec["L_max"] <= 0.3
    assert all(m >= 0 for m in rec["margins"].values())
    assert len(out["feasible"]) == len(out["r"]) and len(out["feasible"][0]) == len(out["L_f"])
    assert_allclose(out["curves"]["delta"][0], rec["delta"])  # the design first, then the family


def test_rapid_infeasible_says_why(client):
    r = client.post("/api/v1/rapid/size", json=REQ | {"compressive_force": 3000.0, "max_outer_diameter": 0.05})
    out = r.json()
    assert r.status_code == 200 and out["recommendation"] is None
    assert set(out["ruled_out_by"]) == {"outer_diameter"} and "outer diameter" in out["message"]


def test_rapid_evaluate_a_clicked_point(client):
    r = client.post("/api/v1/rapid/evaluate", json={"requirements": REQ, "r": 0.03, "L_f": 0.1})
    assert r.status_code == 200
    pt = r.json()["point"]
    g = bm.SimplifiedGeometry(r=0.03, L_f=0.1)
    assert_allclose(pt["simplified_tensile_force"], bm.simplified_force(pt["L_min"], 0, 4e5, 4e5, g), rtol=1e-12)
    # the starting geometry: r_e = r, the prototype's radius ratios, L_fe = L_fc = L_f
    start = bm.Geometry(r_e=0.03, r_i=0.03 * 60.1 / 65.8, r_c=0.03 * 50.1 / 65.8, L_fe=0.1, L_fc=0.1)
    assert_allclose(list(pt["geometry"].values()), list(start.as_dict().values()), rtol=1e-12)
    assert_allclose(pt["tensile_force"], bm.ideal_force(pt["L_min"], 0, 4e5, 4e5, start), rtol=1e-12)
    assert_error_names(client.post("/api/v1/rapid/evaluate", json={"requirements": REQ, "r": 0.03, "L_f": 0.01}),
                       "L_f")


@pytest.mark.parametrize("mutate, field", [
    (lambda b: b.update(stroke=-1), "stroke"),
    (lambda b: b.update(criterion="cheap"), "criterion"),
    (lambda b: b.update(max_reduced_length=0.5), "max_reduced_length"),
    (lambda b: b.update(tensile_force=0, compressive_force=0), "tensile_force"),
    (lambda b: b.pop("supply_pressure"), "supply_pressure"),
])
def test_rapid_bad_input(client, mutate, field):
    body = dict(REQ)
    mutate(body)
    assert_error_names(client.post("/api/v1/rapid/size", json=body), field)


def test_detailed_characteristics(client, geometry):
    r = client.post("/api/v1/detailed/characteristics", json={"geometry": geometry, "pressures": [75e3, 150e3]})
    assert r.status_code == 200, r.text
    out = r.json()
    g = bm.Geometry(**geometry)
    for mode, (pc, pi, pe) in {"tension": (0, 1, 1), "compression_a": (1, 1, 0), "compression_b": (1, 1, 1)}.items():
        assert len(out["curves"][mode]) == 2
        for c in out["curves"][mode]:
            p = c["pressure"]
            assert_allclose(c["F"], bm.ideal_force(np.array(c["L"]), pc * p, pi * p, pe * p, g), rtol=1e-9)
    assert out["stroke"] < out["rapid_stroke"] and out["stroke_loss"] > 0
    assert {w["code"] for w in out["warnings"]} == {"phi_past_half_circle"}  # the curves start at L/L_f = 0.5
    assert out["bifac2"]["compression_gain_bifac3"][-1] is None  # BiFAC2 does not push near L_f


def test_identified_characteristics_figure_15(client):
    r = client.post("/api/v1/identified/characteristics", json={"preset": "prototype", "pressures": [50e3, 75e3]})
    out = r.json()
    assert r.status_code == 200 and len(out["strokes"]) == 2
    assert 14e-3 < out["strokes"][0] < 17.5e-3
    c = out["curves"]["tension"][1]
    p = bm.PROTOTYPE
    assert_allclose(c["F"], bm.identified_force(np.array(c["L"]), 0, 75e3, 75e3, p.geometry, p.identified), rtol=1e-9)


def test_simulate_load(client):
    body = {"preset": "prototype", "load": {"mass": 5.0, "damping": 2000.0, "external_force": {"type": "constant",
            "value": 200.0}}, "supply_pressures": {"i": {"type": "step", "final": 75e3, "time": 0.01},
            "e": {"type": "ramp", "initial": 0, "final": 75e3, "start": 0.0, "end": 0.05}},
            "duration": 0.3, "L0": 0.075, "n_samples": 301}
    r = client.post("/api/v1/identified/simulate", json=body)
    assert r.status_code == 200, r.text
    out = r.json()
    assert len(out["t"]) == 301 and out["p_se"][-1] == 75e3 and out["p_sc"][-1] == 0.0
    # at rest, the actuator force balances the external force
    assert_allclose(out["F"][-1], 200.0, rtol=0.02)


@pytest.mark.parametrize("mutate, field", [
    (lambda b: b.update(duration=60.0), "duration"),
    (lambda b: b["load"].update(mass=0), "mass"),
    (lambda b: b["supply_pressures"].update(x={"type": "constant", "value": 1}), "supply_pressures"),
    (lambda b: b["supply_pressures"].update(i={"type": "ramp", "initial": 0, "final": 1, "start": 1, "end": 0.5}), "end"),
    (lambda b: b["supply_pressures"].update(i={"type": "wave"}), "supply_pressures"),
    (lambda b: b.update(L0=0.09), "L0"),
])
def test_simulate_bad_input(client, mutate, field):
    body = {"preset": "prototype", "load": {"mass": 1.0}, "supply_pressures": {"i": {"type": "constant", "value": 1e4}},
            "duration": 0.1, "L0": 0.075}
    mutate(body)
    assert_error_names(client.post("/api/v1/identified/simulate", json=body), field)


def test_replay_over_http_closed_chambers_and_a_filling_run(client, geometry):
    """POST /identified/replay: closed ports keep P V^gamma (closed form) while the plate moves as
    recorded; an open port driven at constant supply from ambient fills towards that supply."""
    t = np.linspace(0.0, 0.2, 101)
    L = 0.0856 * (0.84 + 0.05 * np.sin(2 * np.pi * 5 * t))
    closed = {"conductance_c": 0, "conductance_i": 0, "conductance_e": 0, "polytropic_index": 1.0}
    body = {"preset": "prototype", "supply": closed, "t": t.tolist(), "L": L.tolist(), "ps_c": [0.0] * 101,
            "ps_i": [0.0] * 101, "ps_e": [0.0] * 101, "initial_pressures": [10e3, 30e3, 20e3]}
    r = client.post("/api/v1/identified/replay", json=body)
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["t"] == t.tolist() and len(out["F"]) == 101
    V = bm.chamber_volumes(L, bm.PROTOTYPE.geometry)  # no dead volume in this supply; isothermal: P V = const
    P0 = np.array([10e3, 30e3, 20e3]) + bm.P_ATM
    expected = P0[:, None] * V[:, :1] / V - bm.P_ATM
    assert_allclose(np.array([out["p_c"], out["p_i"], out["p_e"]]) + bm.P_ATM, expected + bm.P_ATM, rtol=1e-5)

    fill = dict(body, supply=None, L=[0.072] * 101, ps_i=[75e3] * 101, ps_e=[75e3] * 101, initial_pressures=None)
    out = client.post("/api/v1/identified/replay", json=fill).json()
    assert out["p_c"][0] == 0 and max(out["p_c"]) == 0  # the exhausted central port stays at ambient
    assert 0 < out["p_e"][10] < out["p_e"][-1] <= 75e3 * (1 + 1e-9)


@pytest.mark.parametrize(("change", "field"), [
    ({"L": [0.072] * 3}, "L"),
    ({"t": [0.0, 0.1, 0.1, 0.2]}, "t"),
    ({"ps_e": [0.0, 0.0, -2e5, 0.0]}, "ps_e"),
    ({"L": [0.072, 0.072, 0.09, 0.072]}, "L"),
    ({"initial_pressures": [0.0, 0.0]}, "initial_pressures"),
])
def test_replay_bad_input_names_the_field(client, change, field):
    body = {"preset": "prototype", "t": [0.0, 0.1, 0.2, 0.3], "L": [0.072] * 4, "ps_c": [0.0] * 4,
            "ps_i": [0.0] * 4, "ps_e": [0.0] * 4} | change
    assert_error_names(client.post("/api/v1/identified/replay", json=body), field)


def test_supply_effects_over_http(client):
    """A 5 ms valve dead time on the supplied ports delays /identified/step's t99 by 5 ms; replay of
    a constant supply from ambient is the step (the replay convention), with the effect too."""
    effects = [{"name": "valve_i", "params": {"dead_time": 0.005, "opening_time": 1e-5}},
               {"name": "valve_e", "params": {"dead_time": 0.005, "opening_time": 1e-5}}]
    base = {"preset": "prototype", "mode": "tension", "supply_pressure": 75e3, "L": 0.84 * 0.0856, "n_samples": 301}
    plain = client.post("/api/v1/identified/step", json=base).json()
    late = client.post("/api/v1/identified/step", json=base | {"supply_effects": effects}).json()
    assert 0.005 - 2e-6 <= late["t99"] - plain["t99"] <= 0.005 + 1.2e-5
    listing = client.get("/api/v1/supply/effects").json()
    assert listing["valve_e"]["params"] == {"dead_time": "s", "opening_time": "s"}
    replay = client.post("/api/v1/identified/replay", json={
        "preset": "prototype", "t": plain["t"], "L": [0.84 * 0.0856] * 301, "ps_c": [0.0] * 301,
        "ps_i": [75e3] * 301, "ps_e": [75e3] * 301}).json()
    assert np.abs(np.array(replay["p_e"]) - plain["p_e"]).max() < 0.5


@pytest.mark.parametrize(("effect", "field"), [
    ({"name": "valve_x", "params": {}}, "valve_x"),
    ({"name": "valve_e", "params": {"dead_time": 0.001}}, "opening_time"),
    ({"name": "leak_c", "params": {"conductance": -1.0}}, "conductance"),
    ({"name": "leak_c", "params": {"C": 1e-9}}, "must be exactly conductance"),
])
def test_bad_supply_effects_name_the_problem(client, effect, field):
    body = {"preset": "prototype", "mode": "tension", "supply_pressure": 75e3, "L": 0.07, "supply_effects": [effect]}
    assert_error_names(client.post("/api/v1/identified/step", json=body), field)


def test_a_supply_effect_named_twice_is_refused(client):
    e = {"name": "leak_c", "params": {"conductance": 1e-10}}
    body = {"preset": "prototype", "mode": "tension", "supply_pressure": 75e3, "L": 0.07, "supply_effects": [e, e]}
    assert_error_names(client.post("/api/v1/identified/step", json=body), "leak_c")


@pytest.mark.parametrize("history", [
    {"type": "constant", "value": -2e5},
    {"type": "step", "final": -150e3},
    {"type": "ramp", "initial": 0.0, "final": -2e5, "start": 0.0, "end": 0.01},
    {"type": "sine", "mean": 0.0, "amplitude": 1.5e5, "frequency": 10.0},
    {"type": "table", "times": [0.0, 0.01], "values": [0.0, -1e6]},
])
def test_simulate_refuses_supply_pressures_below_vacuum(client, history):
    body = {"preset": "prototype", "load": {"mass": 1.0}, "supply_pressures": {"e": history}, "duration": 0.05,
            "L0": 0.075}
    assert_error_names(client.post("/api/v1/identified/simulate", json=body), "supply_pressures.e")


def test_a_huge_external_force_is_a_422_not_a_500(client):
    """5 MN on 5 kg: the solver's state leaves the finite numbers; the answer says so (422)."""
    body = {"preset": "prototype", "load": {"mass": 5, "external_force": {"type": "constant", "value": 5e6}},
            "supply_pressures": {}, "duration": 0.1, "L0": 0.075}
    r = client.post("/api/v1/identified/simulate", json=body)
    assert r.status_code == 422, r.text
    assert "integrator" in r.text


def test_step_refuses_a_plate_distance_below_the_modelled_range(client):
    body = {"preset": "prototype", "mode": "tension", "supply_pressure": 75e3, "L": 0.001}
    assert_error_names(client.post("/api/v1/identified/step", json=body), "L")


def test_fit_refuses_data_beyond_the_fibre_length(client):
    """86-88 mm on L_f = 85.6 mm: no model there; the fit says which sample, instead of answering RMSE 1e9."""
    n = 20
    data = {"t": list(range(n)), "L": np.linspace(0.086, 0.088, n).tolist(), "p_c": [0.0] * n, "p_i": [5e4] * n,
            "p_e": [5e4] * n, "F": [100.0] * n}
    geometry = {"r_e": 0.0658, "r_i": 0.0601, "r_c": 0.0501, "L_fe": 0.0856, "L_fc": 0.0856}
    r = client.post("/api/v1/identified/fit", json={"geometry": geometry, "data": data})
    body = assert_error_names(r, "L")
    assert "sample 1" in str(body) and "85.6 mm" in str(body)


def test_supply_fit_errors_name_the_api_fields(client):
    one = {"mode": "tension", "supply_pressure": 75e3, "L": 0.072, "t99": 0.056}
    r = client.post("/api/v1/identified/supply-fit", json={"preset": "prototype", "response_times": [one]})
    assert_error_names(r, "response_times")
    assert "tests" not in r.text
    far = [dict(one, L=0.09)] * 9
    assert_error_names(client.post("/api/v1/identified/supply-fit", json={"preset": "prototype",
                                                                          "response_times": far}), "response_times.L")


def test_step_and_simulation_warnings_carry_their_time_ranges(client):
    """Compression A at L/L_f = 0.84: the central chamber leads the intermediate one (a reversed
    central membrane) from the first milliseconds until the pressures meet; the warning says when,
    in t [s], and the same at 31 and 601 samples. The dashboard's default load simulation has no
    warning at 11, 101 or 601 samples."""
    L = 0.84 * bm.PROTOTYPE.geometry.L_f
    outs = [client.post("/api/v1/identified/step", json={"preset": "prototype", "mode": "compression_a",
                                                          "supply_pressure": 75e3, "L": L, "n_samples": n}).json()
            for n in (31, 601)]
    for out in outs:
        w = {x["code"]: x for x in out["warnings"]}["pressure_reversal"]
        assert w["axis"] == "t" and len(w["ranges"]) == 1
        lead = np.array(out["p_c"]) - np.array(out["p_i"])
        assert lead.max() > 10e3
        start, end = w["ranges"][0]
        assert 0 < start < 0.005 and 0.02 < end < out["t99"] * 2
    assert outs[0]["warnings"] == [dict(w, count=outs[0]["warnings"][i]["count"],
                                        indices=outs[0]["warnings"][i]["indices"])
                                   for i, w in enumerate(outs[1]["warnings"])]
    for n in (11, 101, 601):
        sim = client.post("/api/v1/identified/simulate", json={
            "preset": "prototype", "load": {"mass": 5, "damping": 2000,
                                            "external_force": {"type": "constant", "value": 200}},
            "supply_pressures": {p: {"type": "step", "final": 75e3, "time": 0.01} for p in ("i", "e")},
            "duration": 0.3, "L0": 0.075, "n_samples": n})
        assert sim.status_code == 200 and sim.json()["warnings"] == [], (n, sim.json()["warnings"])


def test_detailed_check_of_the_prototype_against_requirements(client, geometry):
    """The prototype at 150 kPa against 300 N pull over 12 mm and 200 N push (compression A):
    passes with the ideal model; the push is compression A's pi r_i^2 p (closed form) and the
    smallest pull is at the stroke's short end (the tension grows with L). Asking 1500 N of pull
    fails, naming tensile_force; the identified model fails on it too (its stiffness pulls the
    other way); a bad safety factor is a 422 that names it."""
    req = {"tensile_force": 300, "stroke": 0.012, "compressive_force": 200, "supply_pressure": 150e3}
    g = bm.PROTOTYPE.geometry
    body = {"geometry": g.as_dict(), "requirements": req}
    out = client.post("/api/v1/detailed/check", json=body).json()
    assert out["pass"] is True, out
    c = {x["name"]: x for x in out["criteria"]}
    L_max = 0.95 * g.L_f
    assert c["compressive_force"]["achieved"] == pytest.approx(np.pi * g.r_i ** 2 * 150e3, rel=1e-9)
    assert c["tensile_force"]["at_L"] == pytest.approx(L_max - 0.012, rel=1e-9)
    assert c["valid_over_stroke"]["passed"] and set(c) == {"tensile_force", "compressive_force", "valid_over_stroke"}
    strong = client.post("/api/v1/detailed/check", json={**body, "requirements": {**req, "tensile_force": 1500}}).json()
    assert strong["pass"] is False and [x["name"] for x in strong["criteria"] if not x["passed"]] == ["tensile_force"]
    sf = client.post("/api/v1/detailed/check", json={**body, "requirements": {**req, "safety_factor": 4}}).json()
    assert not {x["name"]: x for x in sf["criteria"]}["tensile_force"]["passed"]  # 1064 N < 4 x 300 N
    ident = client.post("/api/v1/detailed/check", json={**body, "model": "identified"}).json()
    assert ident["pass"] is False
    assert_error_names(client.post("/api/v1/detailed/check",
                                   json={**body, "requirements": {**req, "safety_factor": 0.5}}), "safety_factor")


SPREAD = [  # feasible requirement sets of different kinds; the first is the one of the issue
    {"tensile_force": 300, "stroke": 0.012, "compressive_force": 200, "supply_pressure": 600e3,
     "max_outer_diameter": 0.09},
    {"tensile_force": 300, "stroke": 0.012, "compressive_force": 200, "supply_pressure": 600e3,
     "max_outer_diameter": 0.09, "criterion": "shortest"},
    {"tensile_force": 500, "stroke": 0.015, "compressive_force": 300, "supply_pressure": 300e3, "safety_factor": 1.5},
    {"tensile_force": 1000, "stroke": 0.03, "compressive_force": 500, "supply_pressure": 500e3,
     "compression_mode": "compression_b", "criterion": "smallest_volume"},
    {"tensile_force": 50, "stroke": 0.005, "supply_pressure": 200e3, "max_length": 0.05, "safety_factor": 2},
    {"tensile_force": 0, "stroke": 0.02, "compressive_force": 800, "supply_pressure": 400e3, "criterion": "shortest"},
    {"tensile_force": 5000, "stroke": 0.04, "compressive_force": 2000, "supply_pressure": 800e3,
     "max_outer_diameter": 0.35, "max_reduced_length": 0.9},
    {"tensile_force": 20, "stroke": 0.003, "compressive_force": 10, "supply_pressure": 100e3,
     "radius_ratios": {"r_i": 0.95, "r_c": 0.85}},
]


@pytest.mark.parametrize("req", SPREAD)
def test_the_recommendation_passes_the_detailed_check(client, req):
    """What stage 1 recommends, stage 2 accepts: the recommendation's `geometry` passes
    /detailed/check with the ideal model and the requirements /rapid/size returns (the same as
    sent), over the whole stroke with the safety factor, no contact and no flagged point."""
    out = client.post("/api/v1/rapid/size", json=req | {"n_grid": 41}).json()
    rec = out["recommendation"]
    assert rec is not None and rec["feasible"], out["message"]
    sent = {k: v for k, v in req.items() if k != "radius_ratios"}
    assert {k: out["requirements"][k] for k in sent} == sent
    check = client.post("/api/v1/detailed/check", json={"geometry": rec["geometry"],
                                                        "requirements": out["requirements"]}).json()
    assert check["pass"] is True, check
    assert check == out["check"]
    g = rec["geometry"]
    ratios = req.get("radius_ratios", {"r_i": 60.1 / 65.8, "r_c": 50.1 / 65.8})
    assert g["r_i"] == pytest.approx(ratios["r_i"] * g["r_e"]) and g["r_c"] == pytest.approx(ratios["r_c"] * g["r_e"])
    assert g["r_e"] == pytest.approx(rec["r"]) and g["L_fe"] == g["L_fc"] == pytest.approx(rec["L_f"])
    by = {c["name"]: c for c in check["criteria"]}
    if req.get("tensile_force"):
        assert by["tensile_force"]["required"] == pytest.approx(req["tensile_force"] * req.get("safety_factor", 1))


def test_the_issues_requirements_were_sized_by_the_simplified_model_alone_and_failed():
    """Without the starting geometry's check the simplified optimum (r = 10.3 mm, L_f = 51.5 mm)
    gives 179 N of the 300 N pull with the ideal model and touches the axis: the point the
    recommendation moves away from."""
    from bifac3_model.design.detailed import check_design
    from bifac3_model.design.requirements import RapidRequirements, starting_geometry

    req = RapidRequirements(tensile_force=300, stroke=0.012, compressive_force=200, supply_pressure=600e3,
                            max_outer_diameter=0.09)
    c = check_design(starting_geometry(0.0103, 0.0515), req)
    failed = {x.name for x in c.criteria if not x.passed}
    assert failed == {"tensile_force", "compressive_force", "valid_over_stroke"}


def test_the_response_time_is_checked_at_stage_3(client):
    """The prototype at 75 kPa over 10 mm: with the identified model and its supply the longest t99
    of tension and compression A at the stroke's ends is the criterion; the same steps asked of
    /identified/step give the same longest t99; 1 ms fails naming response_time; with the ideal
    model a note says it was not checked."""
    g = bm.PROTOTYPE.geometry
    req = {"tensile_force": 50, "stroke": 0.010, "compressive_force": 50, "supply_pressure": 75e3, "response_time": 1.0}
    body = {"geometry": g.as_dict(), "requirements": req, "model": "identified"}
    out = client.post("/api/v1/detailed/check", json=body).json()
    by = {c["name"]: c for c in out["criteria"]}
    L_max = 0.95 * g.L_f
    t99 = [client.post("/api/v1/identified/step", json={"preset": "prototype", "mode": m, "supply_pressure": 75e3,
                                                        "L": L, "n_samples": 10}).json()["t99"]
           for m in ("tension", "compression_a") for L in (L_max - 0.010, L_max)]
    assert by["response_time"]["achieved"] == pytest.approx(max(t99), rel=1e-9)
    assert 0.01 < max(t99) < 0.5 and by["response_time"]["passed"]
    fast = client.post("/api/v1/detailed/check", json={**body, "requirements": {**req, "response_time": 1e-3}}).json()
    assert fast["pass"] is False and "response_time" in [c["name"] for c in fast["criteria"] if not c["passed"]]
    ideal = client.post("/api/v1/detailed/check", json={**body, "model": "ideal"}).json()
    assert "response_time" not in [c["name"] for c in ideal["criteria"]]
    assert any("response_time" in n and "stage 3" in n for n in ideal["notes"])
