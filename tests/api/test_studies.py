"""Studies as job resources: POST /api/v1/studies (202), GET (status, progress, engine, result), DELETE;
the result equals the library's; bad input is a 422 naming the field."""

import math
import time
from datetime import UTC, datetime, timedelta

import pytest

import bifac3_model as bm
from bifac3_model.studies import tolerance_study

from ..helpers import wait_job
from .conftest import assert_error_names

P = bm.PROTOTYPE
TOL = {"r_e": 1e-4, "r_i": 1e-4, "r_c": 1e-4, "c_e": math.radians(0.5), "c_c": math.radians(0.5),
       "k": 0.05 * P.identified.k}
POINTS = [{"mode": "tension", "L": 0.075, "supply_pressure": 75e3, "force_at_least": 200.0},
          {"mode": "compression_a", "L": 0.075, "supply_pressure": 75e3}]


def _wait(client, job_id, timeout=120.0, seen=None):
    return wait_job(client, f"/api/v1/studies/{job_id}", timeout, seen)


def test_a_tolerance_study_runs_as_a_job_and_gives_the_librarys_result(client):
    body = {"kind": "tolerance", "preset": "prototype", "samples": 3000, "tolerances": TOL, "points": POINTS,
            "seed": 4}
    r = client.post("/api/v1/studies", json=body)
    assert r.status_code == 202, r.text
    job = r.json()
    assert r.headers["location"].endswith(f"/api/v1/studies/{job['id']}")
    assert job["engine"] == "local" and job["result"] is None
    seen = []
    done = _wait(client, job["id"], seen=seen)
    assert done["status"] == "done" and done["progress"] == 1.0, done
    assert seen == sorted(seen)
    result = done["result"]
    assert result["engine"] == "local" and result["workers"] >= 1 and result["samples"] == 3000
    lib = tolerance_study(P.geometry, P.identified, P.supply, samples=3000, tolerances=TOL, points=POINTS, seed=4)
    for got, want in zip(result["points"], lib.points, strict=True):
        for what in ("force", "t99", "stroke"):
            assert got[what] == pytest.approx(getattr(want, what).as_dict(), rel=1e-12)
        assert got["valid"] == 3000 and got["p_meets"] == want.p_meets
    assert result["points"][0]["p_meets"] is not None and result["points"][1]["p_meets"] is None
    assert client.get("/api/v1/loops/" + job["id"]).status_code == 404  # a study is not a loop
    assert client.delete(f"/api/v1/studies/{job['id']}").status_code == 204
    assert client.get(f"/api/v1/studies/{job['id']}").status_code == 404


def test_a_cancelled_study_ends_cancelled_without_a_result(client):
    body = {"kind": "tolerance", "preset": "prototype", "samples": 1_000_000, "tolerances": TOL,
            "points": POINTS[:1] * 4}
    job = client.post("/api/v1/studies", json=body).json()
    give_up = time.monotonic() + 60
    while client.get(f"/api/v1/studies/{job['id']}").json()["status"] == "queued" and time.monotonic() < give_up:
        time.sleep(0.05)
    r = client.delete(f"/api/v1/studies/{job['id']}")
    assert r.status_code == 202 and r.json()["cancel_requested"] and r.json()["kind"] == "tolerance"
    end = _wait(client, job["id"], timeout=60)
    assert end["status"] == "cancelled" and end["result"] is None, end
    assert end["kind"] == "tolerance"  # without a result, still the study's kind
    assert client.get("/api/v1/jobs/" + job["id"]).json()["kind"] == "study:tolerance"
    gone = client.get("/api/v1/studies/no-such-study")
    assert gone.status_code == 404 and "study" in gone.json()["detail"][0]["msg"]


@pytest.mark.parametrize("changes, field", [
    ({"kind": "anneal"}, "kind"),
    ({"samples": 1}, "samples"),
    ({"samples": 2_000_000}, "samples"),
    ({"tolerances": {"r_x": 1e-4}}, "tolerances"),
    ({"tolerances": {"r_e": -1e-4}}, "tolerances"),
    ({"points": []}, "points"),
    ({"points": [{"mode": "sideways", "L": 0.075, "supply_pressure": 1e5}]}, "mode"),
    ({"points": [{"mode": "tension", "L": 0.2, "supply_pressure": 1e5}]}, "L"),
    ({"samples": 200_000, "points": POINTS * 25}, "samples"),
    ({"covariance": {"names": ["k", "c_e"], "matrix": [[1.0, 2.0], [2.0, 1.0]]}}, "covariance"),
    ({"covariance": {"names": ["k"], "matrix": [[1.0, 0.0]]}}, "covariance"),
    ({"preset": None}, "geometry"),
    ({"effects": [{"name": "friction", "values": [5.0]}]}, "effects"),
])
def test_bad_studies_are_a_422_naming_the_field(client, changes, field):
    body = {"kind": "tolerance", "preset": "prototype", "samples": 100, "tolerances": TOL, "points": POINTS}
    assert_error_names(client.post("/api/v1/studies", json=body | changes), field)


def test_effects_are_refused_by_name_whatever_they_hold(client):
    """The batched core has no effects: a valid effect or a malformed one, the answer is the same sentence at
    the field, not the effect schema's details."""
    body = {"kind": "tolerance", "preset": "prototype", "samples": 100, "tolerances": TOL, "points": POINTS}
    for effects in ([{"name": "friction", "params": {"F_c": 5.0}}], [{"name": "friction", "values": [5.0]}], [1]):
        detail = client.post("/api/v1/studies", json=body | {"effects": effects}).json()["detail"]
        assert [(d["loc"], d["msg"]) for d in detail] == [
            (["body", "effects"], "`effects` are not in the studies' batched model yet: leave them out")]


def test_a_point_no_drawn_actuator_reaches_has_no_statistics_rather_than_nan(client):
    """Fibres +-5 cm at a point 0.1 mm short of the nominal fibre length: most drawn actuators cannot reach
    it; where none can the statistics are null (JSON has no NaN), and the count says why."""
    body = {"kind": "tolerance", "preset": "prototype", "samples": 2, "tolerances": {"L_fe": 0.05, "L_fc": 0.05},
            "points": [{"mode": "tension", "L": P.geometry.L_f - 1e-4, "supply_pressure": 5e4, "t99_at_most": 1.0}],
            "seed": 2}
    lib = tolerance_study(P.geometry, P.identified, P.supply, samples=2, tolerances=body["tolerances"],
                          points=body["points"], seed=2)
    assert lib.points[0].valid == 0  # this seed draws two short fibres
    done = _wait(client, client.post("/api/v1/studies", json=body).json()["id"])
    point = done["result"]["points"][0]
    assert done["status"] == "done" and point["valid"] == 0 and point["p_meets"] is None
    assert set(point["force"].values()) == {None}


# --- the other kinds --------------------------------------------------------------------------

SENSITIVITY = {"kind": "sensitivity", "preset": "prototype", "method": "sobol", "samples": 64,
               "bounds": {"r_e": [0.0648, 0.0668], "c_e": [0.10, 0.125], "k": [7000.0, 8600.0]},
               "points": POINTS[:1], "seed": 3}
REQUIREMENTS = {"tensile_force": 1000.0, "stroke": 0.015, "compressive_force": 200.0, "supply_pressure": 300e3}
PARETO = {"kind": "pareto", "preset": "prototype", "requirements": REQUIREMENTS, "objectives": ["outer_diameter", "t99"],
          "population": 16, "generations": 6, "seed": 2}
VALVES = {"kind": "valves", "preset": "prototype", "targets": {"tension": 0.05, "compression_b": 0.02}, "L": 0.075,
          "supply_pressure": 75e3}


def _run(client, body):
    r = client.post("/api/v1/studies", json=body)
    assert r.status_code == 202, r.text
    end = _wait(client, r.json()["id"])
    assert end["status"] == "done", end
    return end["result"]


def test_a_sensitivity_study_gives_the_librarys_indices(client):
    from bifac3_model.studies.sensitivity import sensitivity_study

    assert client.post("/api/v1/studies", json=SENSITIVITY).json()["kind"] == "sensitivity"  # at once, not "study"
    res = _run(client, SENSITIVITY)
    lib = sensitivity_study(P.geometry, P.identified, P.supply, method="sobol", samples=64,
                            bounds=SENSITIVITY["bounds"], points=POINTS[:1], seed=3)
    assert res["evaluations"] == 64 * (3 + 2) and res["engine"] == "local"
    assert [o["output"] for o in res["outputs"]] == [o.output for o in lib.outputs]
    for got, want in zip(res["outputs"], lib.outputs, strict=True):
        for j, name in enumerate(lib.inputs):
            for key, values in want.values.items():
                assert got["indices"][name][key] == pytest.approx(float(values[j]), rel=1e-12, abs=1e-15)
    bars = res["figures"]["sensitivity"]["data"]
    assert {b["name"] for b in bars} == {"total ST", "first order S1"}


def test_a_pareto_study_gives_the_librarys_front(client):
    from bifac3_model.design.requirements import RapidRequirements
    from bifac3_model.studies.pareto import default_bounds, pareto_study

    res = _run(client, PARETO)
    lib = pareto_study(RapidRequirements(**REQUIREMENTS), P.identified, P.supply, objectives=("outer_diameter", "t99"),
                       bounds=default_bounds(P.geometry, P.supply), population=16, generations=6, seed=2)
    assert res["designs"] == pytest.approx([dict(d) for d in lib.designs], rel=1e-12)
    scatter = res["figures"]["pareto"]["data"][0]
    assert scatter["customdata"] == list(range(len(lib.designs)))
    assert scatter["x"] == pytest.approx([d["outer_diameter"] * 1e3 for d in lib.designs], rel=1e-12)
    # bounds given for some variables: the others keep their defaults
    res = _run(client, {**PARETO, "bounds": {"C": [4e-9, 1e-8]}})
    lib = pareto_study(RapidRequirements(**REQUIREMENTS), P.identified, P.supply, objectives=("outer_diameter", "t99"),
                       bounds=default_bounds(P.geometry, P.supply) | {"C": (4e-9, 1e-8)}, population=16,
                       generations=6, seed=2)
    assert res["bounds"]["C"] == [4e-9, 1e-8] and res["bounds"]["r_e"] == list(default_bounds(P.geometry,
                                                                                              P.supply)["r_e"])
    assert res["designs"] == pytest.approx([dict(d) for d in lib.designs], rel=1e-12) and res["notes"] == list(lib.notes)


def test_a_valve_study_gives_the_librarys_sizing(client):
    from bifac3_model.studies.valves import valve_sizing

    res = _run(client, VALVES)
    lib = valve_sizing(P.geometry, P.identified, P.supply, targets=VALVES["targets"], L=0.075, supply_pressure=75e3)
    for got, want in zip(res["modes"], lib.modes, strict=True):
        assert got["factor"] == pytest.approx(want.factor, rel=1e-12)
        assert got["conductances"] == pytest.approx(want.conductances, rel=1e-12)
        assert got["t99_check"] == pytest.approx(got["target"], rel=0.01)
        assert len(got["curve"]["t99"]) == len(want.curve_t99)


def test_a_study_is_stored_with_its_design(client, monkeypatch):
    from app.services import studies

    design = client.post("/api/v1/designs", json={"name": "sized", "content": {"notes": "keep me"}}).json()
    body = {"kind": "tolerance", "preset": "prototype", "samples": 20, "tolerances": TOL, "points": POINTS[:1],
            "design_id": design["id"]}
    monkeypatch.setattr(studies, "STUDIES_KEPT", 2)
    ids = []
    for seed in range(3):
        r = client.post("/api/v1/studies", json={**body, "seed": seed})
        ids.append(r.json()["id"])
        res = _wait(client, ids[-1])["result"]
        assert res["design_id"] == design["id"] and res["stored"].startswith("stored with design")
    stored = client.get(f"/api/v1/designs/{design['id']}").json()
    assert stored["content"]["notes"] == "keep me"  # the rest of the design is untouched
    kept = stored["content"]["results"]["studies"]
    assert [s["id"] for s in kept] == ids[::-1][:2]  # newest first, the newest kept
    assert kept[0]["result"]["seed"] == 2 and "figures" not in kept[0]["result"]
    assert kept[0]["result"]["points"] == _wait(client, ids[-1])["result"]["points"]
    # with the request that made it (the actuator as given, to run it again) and when
    assert kept[0]["request"]["preset"] == "prototype"
    assert {k: kept[0]["request"][k] for k in ("kind", "samples", "tolerances", "seed")} == {
        "kind": "tolerance", "samples": 20, "tolerances": TOL, "seed": 2} and "design_id" not in kept[0]["request"]
    assert kept[0]["request"]["points"][0]["L"] == POINTS[0]["L"]
    age = datetime.now(UTC) - datetime.fromisoformat(kept[0]["computed_at"])
    assert timedelta(0) <= age < timedelta(minutes=10)
    # a design that does not exist is a 404 naming the body's field, before anything runs
    r = client.post("/api/v1/studies", json={**body, "design_id": "no-such-design"})
    assert r.status_code == 404 and r.json()["detail"][0]["loc"] == ["body", "design_id"], r.text


@pytest.mark.parametrize("base, changes, field", [
    (SENSITIVITY, {"samples": 100}, "samples"),
    (SENSITIVITY, {"bounds": {"r_c": [0.05, 0.0605]}}, "bounds.r_c"),
    (SENSITIVITY, {"bounds": {"r_e": [0.07, 0.06]}}, "bounds.r_e"),
    (SENSITIVITY, {"bounds": {"r_e": [0.07]}}, "bounds"),
    (SENSITIVITY, {"bounds": {"q": [1, 2]}}, "bounds"),
    (SENSITIVITY, {"method": "fast"}, "method"),
    (SENSITIVITY, {"method": "morris", "samples": 3}, "samples"),
    # SALib draws a million trajectories for minutes, without progress or a way to stop: refused at once
    (SENSITIVITY, {"method": "morris", "samples": 1_000_000, "bounds": {"r_e": [0.0648, 0.0668]}}, "Morris"),
    (SENSITIVITY, {"bounds": {"c_e": [-1.5, 1.5]}}, "bounds.c_e"),
    (SENSITIVITY, {"bounds": {"r_e": [0.055, 0.07]}}, "bounds.r_e"),
    (SENSITIVITY, {"points": [{"mode": "compression_a", "L": 0.00428, "supply_pressure": 75e3}]}, "points"),
    (SENSITIVITY, {"points": [{"mode": "tension", "L": 0.075, "supply_pressure": 0}]}, "supply_pressure"),
    (PARETO, {"objectives": ["t99"]}, "objectives"),
    (PARETO, {"objectives": ["t99", "t99"]}, "objectives"),
    (PARETO, {"objectives": ["t99", "beauty"]}, "objectives"),
    (PARETO, {"bounds": {"r_e": [0.03, 0.1], "dr_e": [0.001, 0.02], "dr_i": [0.002, 0.04], "L_f": [0.04, 0.2],
                         "C": [1e-8, 1e-9]}}, "bounds.C"),
    (PARETO, {"bounds": {"C": [-1e-8, 1e-7]}}, "bounds.C"),  # the others keep their defaults
    (PARETO, {"bounds": {"r_e": [0.02, 0.03], "dr_e": [0.03, 0.04]}}, "no central membrane"),  # r_c < 0 everywhere
    (PARETO, {"bounds": {"r_e": [0.03, 0.1], "dr_e": [0.001, 0.02], "dr_i": [0.002, 0.04], "L_f": [0.04, 0.2],
                         "C": [1e-8, 1e3]}}, "bounds.C"),
    (PARETO, {"requirements": {**REQUIREMENTS, "stroke": -1}}, "stroke"),
    (PARETO, {"population": 2}, "population"),
    (VALVES, {"targets": {"tension": -0.1}}, "targets"),
    (VALVES, {"targets": {}}, "targets"),
    (VALVES, {"targets": {"upwards": 0.1}}, "targets"),
    (VALVES, {"L": 0.2}, "L"),
    # below 0.5 L_f the prototype's chambers are outside the model: refused at once, not a failed job
    (VALVES, {"L": 0.005}, "L"),
    # a step of a few Pa settles at once (t99 = 0): refused, as the rapid design refuses it
    (VALVES, {"supply_pressure": 1.0}, "supply_pressure"),
    (SENSITIVITY, {"points": [{"mode": "tension", "L": 0.075, "supply_pressure": 1e-3}]}, "supply_pressure"),
    ({"kind": "tolerance", "preset": "prototype", "samples": 10, "tolerances": {},
      "points": [{"mode": "compression_a", "L": 0.00428, "supply_pressure": 75e3}]}, {}, "points"),
    (VALVES, {"span": [2.0, 5.0]}, "span"),
    (VALVES, {"supply": {"conductance_c": 0.0, "conductance_i": 4e-8, "conductance_e": 4e-8},
              "targets": {"compression_a": 0.1}}, "supply"),
])
def test_bad_studies_of_each_kind_are_a_422_naming_the_field(client, base, changes, field):
    assert_error_names(client.post("/api/v1/studies", json={**base, **changes}), field)


def test_the_application_starts_without_the_study_libraries():
    """SALib (with pandas), pymoo and distributed are imported at a worker's first study of their kind, not
    with the application: its workers' start-up does not pay for them."""
    import subprocess
    import sys

    code = ("import sys, app.main; print(sorted(m for m in ('SALib', 'pymoo', 'distributed', 'pandas') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_a_missing_or_unknown_kind_is_named_with_the_known_ones(client):
    """In the API's words, with the kinds it knows (pydantic's own are "Unable to extract tag using
    discriminator 'kind'" at the body)."""
    body = {"preset": "prototype", "samples": 100, "tolerances": TOL, "points": POINTS}
    for sent, msg in ((body, "`kind` is required: one of tolerance, sensitivity, pareto, valves"),
                      (body | {"kind": "anneal"}, "`kind` must be one of tolerance, sensitivity, pareto, valves; got "
                                                  "'anneal'")):
        detail = client.post("/api/v1/studies", json=sent).json()["detail"]
        assert [(d["loc"], d["msg"]) for d in detail] == [(["body", "kind"], msg)]
    # an unknown preset of 100 000 characters is not echoed back
    r = client.post("/api/v1/studies", json=body | {"kind": "tolerance", "preset": "x" * 100_000})
    assert r.status_code == 422 and len(r.content) < 500 and r.json()["detail"][0]["loc"] == ["body", "preset"]
