import numpy as np
import pytest
from numpy.testing import assert_allclose

import bifac3_model as bm
from bifac3_model.effects import Effect

from ..helpers import CANONICAL_HEADER, dataset_csv
from .conftest import assert_error_names

P = bm.PROTOTYPE


@pytest.fixture(scope="module")
def friction_data():
    return bm.synthetic_campaign(P.geometry, P.identified, [Effect("friction", (15.0,))], seed=1)[0]


def upload(client, text, name="bench"):
    return client.post(f"/api/v1/datasets?name={name}", content=text.encode(), headers={"content-type": "text/csv"})


def test_upload_get_delete_dataset(client, friction_data):
    r = upload(client, dataset_csv(friction_data))
    assert r.status_code == 201, r.text
    meta = r.json()
    assert meta["n_samples"] == 598 and meta["modes"]["tension"] == 184 and meta["sweeps"] == 26
    got = client.get(f"/api/v1/datasets/{meta['id']}").json()
    assert_allclose(got["data"]["L"], friction_data.L, rtol=1e-15)
    assert_allclose(got["data"]["p_i"], friction_data.p_i, rtol=1e-15)
    assert [d["id"] for d in client.get("/api/v1/datasets").json()] == [meta["id"]]
    assert client.delete(f"/api/v1/datasets/{meta['id']}").status_code == 204
    assert_error_names(client.get(f"/api/v1/datasets/{meta['id']}"), "dataset", status=404)


def test_units_in_the_header_are_converted(client):
    text = "t_ms,L_m,p_c_bar,p_i_psi,p_e_Pa,F_kN\n" + "".join(f"{i},{0.07 + i * 1e-4},0.5,10,75000,0.1\n"
                                                            for i in range(12))
    d = client.get(f"/api/v1/datasets/{upload(client, text).json()['id']}").json()["data"]
    assert_allclose(d["t"][1], 1e-3)
    assert_allclose(d["p_c"][0], 0.5e5)
    assert_allclose(d["p_i"][0], 10 * 6894.757293168361)
    assert_allclose(d["F"][0], 100.0)


GOOD = CANONICAL_HEADER + "".join(f"{i * 0.1},{70 + i * 0.1},0,75,75,{100 + i}\n" for i in range(20))


@pytest.mark.parametrize("text, where", [
    ("", "empty"),
    (GOOD.replace("F_N", "F_kg"), "F_kg"),
    (GOOD.replace("p_i_kPa,", ""), "p_i"),
    (GOOD.replace("75,75,105", "75,abc,105"), "line 7"),
    (GOOD.replace("75,75,106", "75,nan,106"), "line 8"),
    (GOOD.replace("F_N", "t_s"), "twice"),
    (GOOD.replace("0,75,75,107", "0,75,75"), "line 9"),
    (CANONICAL_HEADER + "0,70,0,75,75,100\n", "at least 10"),
    (GOOD.replace("0,75,75,108", "0,-200,75,108"), "below -1 atm"),
])
def test_bad_csv_names_line_and_column_and_stores_nothing(client, text, where):
    r = upload(client, text)
    assert r.status_code == 422, r.text
    assert where in r.json()["detail"][0]["msg"]
    assert client.get("/api/v1/datasets").json() == []


def test_too_large_upload_is_413(client):
    big = GOOD + ("1,70,0,75,75,100\n" * 400_000)
    r = upload(client, big)
    assert r.status_code == 413 and "limit" in r.json()["detail"][0]["msg"]
    assert client.get("/api/v1/datasets").json() == []


def test_datasets_survive_a_restart(db_path, friction_data):
    import warnings

    from app.main import create_app
    from app.settings import Settings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from fastapi.testclient import TestClient
    with TestClient(create_app(Settings(database=db_path))) as c:
        i = upload(c, dataset_csv(friction_data)).json()["id"]
    with TestClient(create_app(Settings(database=db_path))) as c:
        assert c.get(f"/api/v1/datasets/{i}").json()["n_samples"] == 598


def test_loop_over_http_and_the_model_it_returns(client, friction_data):
    i = upload(client, dataset_csv(friction_data)).json()["id"]
    r = client.post("/api/v1/identified/loop", json={"geometry": P.geometry.as_dict(), "dataset_id": i})
    assert r.status_code == 200, r.text
    rep = r.json()
    assert [e["name"] for e in rep["effects"]] == ["friction"]
    assert rep["heldout"]["after_rmse"] < 0.5 * rep["heldout"]["before_rmse"]
    assert set(rep["baseline"]["params"]) == {"k", "c_m", "c_e", "c_c"}
    assert set(rep["figures"]) == {"measured_vs_model", "residuals", "residual_structure", "diagnostics"}
    assert "friction" not in rep["rejected"] and rep["physical_explanation"]
    # the returned model is first-class: /forces reproduces the library's augmented model
    m = rep["model"]
    pts = {"L": [0.07, 0.07], "p_c": [0, 0], "p_i": [5e4, 5e4], "p_e": [5e4, 5e4], "dL_dt": [0.01, -0.01]}
    F = client.post("/api/v1/forces", json={"model": "identified", "geometry": P.geometry.as_dict(),
                                            "identified": m["identified"], "effects": m["effects"],
                                            "points": pts}).json()["F"]
    params = bm.IdentifiedParameters(**m["identified"])
    eff = [Effect("friction", (m["effects"][0]["params"]["F_fr"],))]
    expected = bm.augmented_force(np.array(pts["L"]), 0, 5e4, 5e4, P.geometry, params, eff,
                                  direction=np.tanh(np.array(pts["dL_dt"]) / 1e-3), measured=False)
    assert_allclose(F, expected, rtol=1e-9)
    assert F[0] - F[1] == pytest.approx(2 * m["effects"][0]["params"]["F_fr"], rel=1e-3, abs=1.0)
    # ... and the identified stage runs with it; a design keeps it
    step = client.post("/api/v1/identified/step", json={"preset": "prototype", "effects": m["effects"],
                                                        "mode": "tension", "supply_pressure": 75e3, "L": 0.075})
    assert step.status_code == 200
    d = client.post("/api/v1/designs", json={"name": "with friction", "content": {
        "identified": {"preset": "prototype", "identified": m["identified"], "effects": m["effects"]}}})
    assert d.json()["content"]["identified"]["effects"][0]["name"] == "friction"
    html = client.post("/api/v1/identified/loop?format=html", json={"geometry": P.geometry.as_dict(), "dataset_id": i})
    assert html.status_code == 200 and "Effects added" in html.text and "friction" in html.text


def test_fit_endpoint_joint_and_sequential(client, friction_data):
    data = {k: getattr(friction_data, k).tolist() for k in ("t", "L", "p_c", "p_i", "p_e", "F")}
    for method in ("joint", "sequential"):
        r = client.post("/api/v1/identified/fit", json={"geometry": P.geometry.as_dict(), "data": data,
                                                        "method": method})
        assert r.status_code == 200, r.text
        assert abs(r.json()["params"]["k"] - 7800) < 300


@pytest.mark.parametrize("body, field", [
    ({"dataset_id": "nope"}, "dataset"),
    ({}, "dataset_id"),
    ({"data": {"t": [0.0], "L": [0.07], "p_c": [0.0], "p_i": [0.0], "p_e": [0.0], "F": [0.0]}}, "at least 10"),
    ({"dataset_id": "x", "candidates": ["magic"]}, "candidates"),
])
def test_loop_bad_input(client, body, field):
    r = client.post("/api/v1/identified/loop", json={"geometry": P.geometry.as_dict()} | body)
    assert r.status_code in (404, 422)
    assert field in str(r.json())


def test_supply_fit_from_a_measured_step(client):
    true = bm.SupplyParameters(4e-8, 2.5e-8, 3e-8, critical_pressure_ratio=0.35)
    r = bm.step_response(P.geometry, P.identified, true, mode="tension", supply_pressure=75e3, L=0.075,
                         duration=0.3, n_samples=301)
    rng = np.random.default_rng(0)
    body = {"preset": "prototype", "supply": {**true.as_dict(), "conductance_i": 1e-8, "conductance_e": 1e-8,
                                              "critical_pressure_ratio": 0.5},
            "step": {"mode": "tension", "supply_pressure": 75e3, "L": 0.075, "t": r.t.tolist(),
                     "p_c": r.p_c.tolist(), "p_i": (r.p_i + rng.normal(0, 100, 301)).tolist(),
                     "p_e": (r.p_e + rng.normal(0, 100, 301)).tolist()}}
    out = client.post("/api/v1/identified/supply-fit", json=body)
    assert out.status_code == 200, out.text
    s = out.json()["supply"]
    assert_allclose([s["conductance_i"], s["conductance_e"]], [2.5e-8, 3e-8], rtol=0.02)
    assert_allclose(s["critical_pressure_ratio"], 0.35, atol=0.02)


def test_supply_fit_from_response_times(client):
    tests = [{"mode": m, "supply_pressure": 75e3, "L": x * 0.0856, "t99": t} for m, x, t in bm.TABLE_1]
    out = client.post("/api/v1/identified/supply-fit", json={"preset": "prototype", "response_times": tests})
    assert out.status_code == 200, out.text
    assert max(abs(e) for e in out.json()["relative_error"]) < 0.06


def test_effects_and_units_listing(client):
    eff = client.get("/api/v1/effects").json()
    assert {"friction", "load_cell_gain", "circumferential_stretch", "data_driven"} <= set(eff)
    assert eff["friction"]["params"] == {"F_fr": "N"}
    units = client.get("/api/v1/units").json()
    assert units["pressure"]["kPa"] == 1000.0 and units["length"]["mm"] == 1e-3
