import numpy as np
import pytest
from numpy.testing import assert_allclose

import bifac3_model as bm
from bifac3_model.model.effects import Effect

from ..helpers import CANONICAL_HEADER, TRANSIENT_HEADER, dataset_csv
from ..support import bench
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
    assert set(rep["figures"]) == {"measured_vs_model", "residuals", "residual_structure", "diagnostics", "outliers"}
    assert rep["outliers"]["count"] == 0 and rep["heldout"]["after"]["rmse_inliers"] == rep["heldout"]["after"]["rmse"]
    assert "friction" not in rep["rejected"] and rep["physical_explanation"]
    # the returned model is first-class: /forces reproduces the library's augmented model
    m = rep["model"]
    pts = {"L": [0.07, 0.07], "p_c": [0, 0], "p_i": [5e4, 5e4], "p_e": [5e4, 5e4], "dL_dt": [0.01, -0.01]}
    F = client.post("/api/v1/forces", json={"model": "identified", "geometry": P.geometry.as_dict(),
                                            "identified": m["identified"], "effects": m["effects"],
                                            "points": pts}).json()["F"]
    params = bm.IdentifiedParameters(**m["identified"])
    eff = [Effect("friction", (m["effects"][0]["params"]["F_fr"],))]
    # the documented direction rule: tanh(v / 0.1 mm/s)
    expected = bm.augmented_force(np.array(pts["L"]), 0, 5e4, 5e4, P.geometry, params, eff,
                                  direction=np.tanh(np.array(pts["dL_dt"]) / 1e-4), measured=False)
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


def test_fit_endpoint_joint_and_sequential(client):
    """On a campaign of the prototype with nothing undeclared, both methods find its k within 4 of their
    standard errors."""
    clean = bm.synthetic_campaign(P.geometry, P.identified, (), seed=1)[0]
    data = {k: getattr(clean, k).tolist() for k in ("t", "L", "p_c", "p_i", "p_e", "F")}
    for method in ("joint", "sequential"):
        r = client.post("/api/v1/identified/fit", json={"geometry": P.geometry.as_dict(), "data": data,
                                                        "method": method})
        assert r.status_code == 200, r.text
        fit = r.json()
        assert abs(fit["params"]["k"] - P.identified.k) < 4 * fit["stderr"]["k"], (method, fit["params"], fit["stderr"])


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


# --- recorded transients --------------------------------------------------------------------


@pytest.fixture(scope="module")
def transients():
    """Six runs: the three modes, 75 kPa at L/L_f = 0.88, twice each (run ids 0-5 in that order)."""
    return bm.synthetic_transient_campaign(P.geometry, P.identified, P.supply, reduced_lengths=(0.88,), repeats=2,
                                           seed=2)


def _cells(text):
    """The CSV's printed values, read with the csv module: header, then rows of strings."""
    import csv

    rows = list(csv.reader(text.splitlines()))
    return rows[0], rows[1:]


def test_transient_round_trip_csv_upload_get_csv(client, transients):
    text = dataset_csv(transients, digits=7)
    assert text.startswith(TRANSIENT_HEADER)
    r = upload(client, text, "steps")
    assert r.status_code == 201, r.text
    got = client.get(f"/api/v1/datasets/{r.json()['id']}").json()
    assert got["kind"] == "transient"
    data = got["data"]
    header, rows = _cells(text)
    # the printed cells, converted by hand: s, mm -> m, kPa -> Pa, N
    to_si = {"t_s": 1.0, "L_mm": 1e-3, "F_N": 1.0} | {h: 1e3 for h in header if h.endswith("_kPa")}
    assert data["run"] == [int(row[0]) for row in rows]
    for j, h in enumerate(header[1:], start=1):
        key = h.rsplit("_", 1)[0]
        assert_allclose(data[key], [float(row[j]) * to_si[h] for row in rows], rtol=1e-15, atol=0, err_msg=h)
        # ... which are the campaign's arrays to the 7 printed digits (half a unit of the 7th: 5e-7)
        assert_allclose(data[key], getattr(transients, key), rtol=5.0001e-7, atol=0, err_msg=h)
    # and the stored dataset writes the same file again
    assert dataset_csv(bm.TransientDataset.from_dict(data), digits=7) == text


def test_transient_exact_round_trip(client, transients):
    got = client.get(f"/api/v1/datasets/{upload(client, dataset_csv(transients)).json()['id']}").json()["data"]
    for key in ("t", "L", "p_c", "F", "ps_c", "ps_e"):
        assert_allclose(got[key], getattr(transients, key), rtol=2.3e-16, atol=0, err_msg=key)  # one rounding


def test_transient_kind_and_summary_in_the_answer_the_list_and_get(client, transients, friction_data):
    static = upload(client, dataset_csv(friction_data), "sweeps").json()
    meta = upload(client, dataset_csv(transients, digits=7), "steps").json()
    # the campaign's cells, written down: 6 runs of 0.3 s at 1 kHz, two per mode in nesting order
    runs = [{"run": i, "mode": m, "n_samples": 301, "duration": pytest.approx(0.3, rel=1e-12)}
            for i, m in enumerate(["tension"] * 2 + ["compression_a"] * 2 + ["compression_b"] * 2)]
    expected = {"kind": "transient", "n_samples": 6 * 301, "n_runs": 6, "sweeps": None, "runs": runs,
                "modes": {"tension": 602, "compression_a": 602, "compression_b": 602}}
    listed = {d["id"]: d for d in client.get("/api/v1/datasets").json()}
    for answer in (meta, client.get(f"/api/v1/datasets/{meta['id']}").json(), listed[meta["id"]]):
        assert {k: answer[k] for k in expected} == expected
    assert listed[static["id"]]["kind"] == "static"
    assert listed[static["id"]]["sweeps"] == 26 and listed[static["id"]]["modes"]["tension"] == 184
    assert listed[static["id"]]["n_runs"] is None and listed[static["id"]]["runs"] is None
    assert "data" not in listed[meta["id"]]


def test_static_endpoints_refuse_a_transient_dataset(client, transients, friction_data):
    transient = upload(client, dataset_csv(transients, digits=7)).json()["id"]
    static = upload(client, dataset_csv(friction_data)).json()["id"]
    g = P.geometry.as_dict()
    for path, body, field in (
        ("/api/v1/identified/loop", {"dataset_id": transient}, "dataset_id"),
        ("/api/v1/identified/fit", {"dataset_id": transient}, "dataset_id"),
        ("/api/v1/identified/loop", {"dataset_id": static, "heldout_dataset_id": transient}, "heldout_dataset_id"),
    ):
        r = client.post(path, json={"geometry": g} | body)
        detail = assert_error_names(r, field)["detail"][0]
        assert detail["loc"] == ["body", field]
        assert "transient dataset" in detail["msg"] and "6 runs" in detail["msg"] and "static campaign" in detail["msg"]


def _row(run=0, t=0.0, L=70.0, p=75.0, F=100.0, ps=75.0):
    return f"{run},{t},{L},{p},{p},0,{F},{ps},{ps},0\n"


GOOD_TRANSIENT = TRANSIENT_HEADER + "".join(_row(0, k * 0.001) for k in range(4)) + "".join(
    _row(1, k * 0.001) for k in range(3))
"""Run 0 on lines 2-5, run 1 on lines 6-8."""


def _replace_line(text, line, row):
    lines = text.splitlines(keepends=True)
    lines[line - 1] = row
    return "".join(lines)


@pytest.mark.parametrize("text, words", [
    (GOOD_TRANSIENT.replace(",ps_e_kPa", "").replace(",0\n", "\n"), ["line 1", "ps_e_<unit>", "missing"]),
    (GOOD_TRANSIENT.replace("run,", "", 1), ["line 1", "'run'", "missing"]),
    (GOOD_TRANSIENT.replace(",ps_c_kPa", ",ps_c_kg"), ["line 1", "'ps_c_kg'", "unknown unit"]),
    (TRANSIENT_HEADER, ["line 1", "'run'", "at least one run"]),
    (GOOD_TRANSIENT + _row(2, 0.0), ["line 9", "'run'", "run 2 has a single sample"]),
    (GOOD_TRANSIENT + _row(0, 0.5) + _row(0, 0.6), ["line 9", "'run'", "run 0 reappears after run 1",
                                                    "start at line 2"]),
    (_replace_line(GOOD_TRANSIENT, 4, _row(0, 0.0005)), ["line 4", "'t_s'", "goes backwards within run 0"]),
    (_replace_line(GOOD_TRANSIENT, 4, _row(0, 0.001)), ["line 4", "'t_s'", "repeats within run 0"]),
    (_replace_line(GOOD_TRANSIENT, 7, _row("1.5", 0.001)), ["line 7", "'run'", "not an integer"]),
    (_replace_line(GOOD_TRANSIENT, 7, _row("one", 0.001)), ["line 7", "'run'", "not an integer"]),
    (_replace_line(GOOD_TRANSIENT, 7, _row("-1", 0.001)), ["line 7", "'run'", "[0, "]),
    (_replace_line(GOOD_TRANSIENT, 3, _row(0, 0.001, ps="nan")), ["line 3", "'ps_c_kPa'", "finite"]),
    (_replace_line(GOOD_TRANSIENT, 3, _row(0, 0.001, F="inf")), ["line 3", "'F_N'", "finite"]),
    (_replace_line(GOOD_TRANSIENT, 5, _row(0, 0.003, ps="abc")), ["line 5", "'ps_c_kPa'", "not a number"]),
    # the JSON schemas' bounds: L in [1e-6, 10] m, pressures in [-1 atm + 1 kPa, 1e8 Pa], |t| <= 1e3 s
    (_replace_line(GOOD_TRANSIENT, 3, _row(0, 0.001, L=10000.5)), ["line 3", "'L_mm'", "[0.001, 10000] mm"]),
    (_replace_line(GOOD_TRANSIENT, 3, _row(0, 0.001, L=0)), ["line 3", "'L_mm'", "plate distance"]),
    (_replace_line(GOOD_TRANSIENT, 3, _row(0, 0.001, ps=-100.5)), ["line 3", "'ps_c_kPa'", "below -1 atm + 1 kPa"]),
    (_replace_line(GOOD_TRANSIENT, 3, _row(0, 0.001, p=-200)), ["line 3", "'p_c_kPa'", "below -1 atm"]),
    (_replace_line(GOOD_TRANSIENT, 3, _row(0, 0.001, ps=100001)), ["line 3", "'ps_c_kPa'", "above"]),
    (_replace_line(GOOD_TRANSIENT, 5, _row(0, 1000.5)), ["line 5", "'t_s'", "[-1000, 1000] s"]),
    (_replace_line(GOOD_TRANSIENT, 5, _row(0, 0.003)[:-3] + "\n"), ["line 5", "fields"]),
])
def test_bad_transient_csv_names_line_and_column_and_stores_nothing(client, friction_data, text, words):
    before = upload(client, dataset_csv(friction_data)).json()["id"]
    r = upload(client, text)
    assert r.status_code == 422, r.text
    msg = r.json()["detail"][0]["msg"]
    for w in words:
        assert w in msg, msg
    assert [d["id"] for d in client.get("/api/v1/datasets").json()] == [before]


def test_the_good_transient_file_is_accepted(client):
    """The file the cases above spoil is itself valid: two runs of 4 and 3 samples supplying the
    central and intermediate ports (compression A)."""
    r = upload(client, GOOD_TRANSIENT)
    assert r.status_code == 201, r.text
    assert [(x["run"], x["n_samples"], x["mode"]) for x in r.json()["runs"]] == [(0, 4, "compression_a"),
                                                                                (1, 3, "compression_a")]
    assert r.json()["runs"][0]["duration"] == pytest.approx(0.003, rel=1e-12)


@pytest.mark.parametrize("column, value, accepted", [
    ("L_m", "10", True), ("L_m", "10.000001", False),
    ("L_m", "1e-6", True), ("L_m", "9.99e-7", False),
    ("ps_c_Pa", "-100325", True), ("ps_c_Pa", "-100325.01", False),
    ("ps_c_Pa", "1e8", True), ("ps_c_Pa", "1.0000001e8", False),
    ("t_s", "1000", True), ("t_s", "1000.001", False),
])
def test_the_bounds_are_the_json_apis(client, column, value, accepted):
    """Just inside and just outside each bound, on line 3: the CSV import and the JSON schema of
    POST /identified/replay (the endpoint that takes a recorded run) agree."""
    from pydantic import ValidationError

    from app.schemas import ReplayIn

    header = ["run", "t_s", "L_m", "p_c_kPa", "p_i_kPa", "p_e_kPa", "F_N", "ps_c_Pa", "ps_i_kPa", "ps_e_kPa"]
    rows = [{"t_s": "999.5", "L_m": "0.075", "ps_c_Pa": "0"}, {"t_s": "999.51", "L_m": "0.075", "ps_c_Pa": "0"}]
    rows[1][column] = value
    csv_text = ",".join(header) + "\n" + "".join(",".join(r.get(h, "0") for h in header) + "\n" for r in rows)
    r = upload(client, csv_text)
    assert r.status_code == (201 if accepted else 422), r.text
    if not accepted:
        assert "line 3" in r.json()["detail"][0]["msg"] and repr(column) in r.json()["detail"][0]["msg"]
    replay = {"preset": "prototype", "t": [float(r["t_s"]) for r in rows], "L": [float(r["L_m"]) for r in rows],
              "ps_c": [float(r["ps_c_Pa"]) for r in rows], "ps_i": [0.0, 0.0], "ps_e": [0.0, 0.0]}
    try:
        ReplayIn.model_validate(replay)
    except ValidationError as exc:
        assert not accepted, exc
        assert {e["type"] for e in exc.errors()} <= {"less_than_equal", "greater_than_equal"}, exc
    else:
        assert accepted


def test_a_run_longer_than_the_replay_takes_is_refused(client):
    from app.schemas import MAX_SAMPLES

    rows = "".join(_row(3, k * 1e-3) for k in range(MAX_SAMPLES + 1))
    r = upload(client, TRANSIENT_HEADER + rows)
    assert r.status_code == 422
    msg = r.json()["detail"][0]["msg"]
    assert f"line {MAX_SAMPLES + 2}" in msg and "'run'" in msg and str(MAX_SAMPLES) in msg
    assert client.get("/api/v1/datasets").json() == []
    ok = upload(client, TRANSIENT_HEADER + "".join(_row(3, k * 1e-3) for k in range(MAX_SAMPLES)))
    assert ok.status_code == 201 and ok.json()["runs"][0]["n_samples"] == MAX_SAMPLES


def test_static_files_get_the_json_bounds_too(client):
    for text, where in ((GOOD.replace("0.8,70.8,", "0.8,10000.5,"), ["line 10", "'L_mm'", "[0.001, 10000] mm"]),
                        (GOOD.replace("0,75,75,105", "0,2e5,75,105"), ["line 7", "'p_i_kPa'", "above"]),
                        (GOOD.replace("0,75,75,106", "0,75,75,2e9"), ["line 8", "'F_N'", "force"])):
        r = upload(client, text)
        assert r.status_code == 422, r.text
        for w in where:
            assert w in r.json()["detail"][0]["msg"], r.text
    assert client.get("/api/v1/datasets").json() == []


def test_a_database_of_the_previous_version_serves_its_datasets_with_kind_and_summary(db_path, friction_data):
    """A SQLite file whose datasets table predates `kind` and `summary`: it opens, its dataset is
    static with the summary of the campaign (computed once, then kept), and transients can be added."""
    import json
    import sqlite3
    import warnings

    from app.main import create_app
    from app.settings import Settings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from fastapi.testclient import TestClient
    with sqlite3.connect(db_path) as conn:  # the table without the columns ADDED_COLUMNS adds
        conn.execute("CREATE TABLE datasets (id VARCHAR(36) NOT NULL, name VARCHAR(200) NOT NULL, "
                     "n_samples INTEGER NOT NULL, data TEXT NOT NULL, created_at VARCHAR(40) NOT NULL, PRIMARY KEY (id))")
        conn.execute("INSERT INTO datasets VALUES (?, ?, ?, ?, ?)",
                     ("old-1", "bench 2024", friction_data.n, json.dumps(friction_data.as_dict()),
                      "2024-01-01T00:00:00.000+00:00"))
    with TestClient(create_app(Settings(database=db_path))) as c:
        [old] = c.get("/api/v1/datasets").json()
        # the campaign's layout (test_upload_get_delete_dataset): 26 sweeps, 184 tension samples
        assert old["kind"] == "static" and old["sweeps"] == 26 and old["modes"]["tension"] == 184
        assert old["n_samples"] == 598 and old["runs"] is None
        got = c.get("/api/v1/datasets/old-1").json()
        assert got["sweeps"] == 26 and got["data"]["L"] == friction_data.L.tolist()
        assert upload(c, GOOD_TRANSIENT).status_code == 201
        assert sorted(d["kind"] for d in c.get("/api/v1/datasets").json()) == ["static", "transient"]
    with sqlite3.connect(db_path) as conn:
        kept = conn.execute("SELECT kind, summary FROM datasets WHERE id = 'old-1'").fetchone()
    assert kept[0] == "static" and json.loads(kept[1])["sweeps"] == 26


def test_the_documented_transient_example_reads_as_documented(client):
    """docs/measured_data.md's example file: two runs of 2 samples, tension then compression A."""
    from pathlib import Path

    doc = (Path(__file__).parents[2] / "docs" / "measured_data.md").read_text()
    start = doc.index("    " + TRANSIENT_HEADER)
    block = doc[start:doc.index("\n\n", start)]
    text = "".join(line[4:] + "\n" for line in block.splitlines())
    assert text.count("\n") == 5
    r = upload(client, text)
    assert r.status_code == 201, r.text
    assert [(x["run"], x["mode"], x["n_samples"]) for x in r.json()["runs"]] == [(0, "tension", 2),
                                                                                (1, "compression_a", 2)]


def test_transient_units_any_order_and_extra_columns(client):
    header = "note,ps_e_Pa,ps_i_psi,ps_c_bar,F_kN,p_e_MPa,p_i_kPa,p_c_kPa,L_m,t_ms,run"
    rows = "".join(f"x,0,10,0.75,0.1,0.01,{20 + k},{30 + k},0.075,{k},7\n" for k in range(3))
    d = client.get(f"/api/v1/datasets/{upload(client, header + chr(10) + rows).json()['id']}").json()
    assert d["kind"] == "transient" and d["runs"] == [{"run": 7, "mode": "compression_a", "n_samples": 3,
                                                       "duration": pytest.approx(2e-3, rel=1e-12)}]
    data = d["data"]
    assert data["run"] == [7, 7, 7] and "note" not in data
    assert_allclose(data["t"], [0.0, 1e-3, 2e-3], rtol=1e-15)
    assert_allclose(data["ps_c"], 0.75e5, rtol=1e-15)
    assert_allclose(data["ps_i"], 10 * 6894.757293168361, rtol=1e-15)
    assert_allclose(data["p_e"], 1e4, rtol=1e-15)
    assert_allclose(data["p_c"], [30e3, 31e3, 32e3], rtol=1e-15)
    assert_allclose(data["F"], 100.0, rtol=1e-15)


@pytest.mark.parametrize("effects", [[Effect("friction", (6.0,))],
                                     pytest.param([Effect("friction", (6.0,)), Effect("load_cell_gain", (0.03,)),
                                                   Effect("pressure_sensor_i", (2e3, 0.0))],
                                                  marks=pytest.mark.slow, id="three effects")])
def test_the_loops_model_through_forces_predicts_what_the_loop_reported(client, effects):
    """The loop's `model`, sent to POST /forces as returned (plus the geometry and the held-out
    series with its times), predicts the held-out readings with the RMSE the loop reported: the
    same friction direction (from the series, held at the stops and reversals), the same sensor effects, the
    same pressure-noise averaging. At the bench's speed the whole fitted friction is applied; the RMSE is
    within 1.3 x that of the injected model with the bench's own direction of each sample (its sweep's,
    the sweep before's at a turning point, where the plate is at rest)."""
    train = bm.synthetic_campaign(P.geometry, P.identified, effects, seed=21)[0]
    hold = bm.identification.testbench.synthetic_campaign_with_truth(P.geometry, P.identified, effects, seed=22)
    ids = [upload(client, dataset_csv(d), name=n).json()["id"] for d, n in ((train, "train"), (hold.data, "hold"))]
    r = client.post("/api/v1/identified/loop", json={"geometry": P.geometry.as_dict(), "dataset_id": ids[0],
                                                     "heldout_dataset_id": ids[1]})
    assert r.status_code == 200, r.text
    loop = r.json()
    assert "friction" in {e["name"] for e in loop["model"]["effects"]}
    data = client.get(f"/api/v1/datasets/{ids[1]}").json()["data"]
    points = {k: data[k] for k in ("L", "p_c", "p_i", "p_e", "t")}
    f = client.post("/api/v1/forces", json=loop["model"] | {"geometry": P.geometry.as_dict(), "points": points})
    assert f.status_code == 200, f.text
    rmse = float(np.sqrt(np.mean((np.asarray(f.json()["F"]) - np.asarray(data["F"])) ** 2)))
    assert rmse == pytest.approx(loop["heldout"]["after"]["rmse"], rel=1e-9), (rmse, loop["heldout"])
    d = hold.data
    truth = bm.augmented_force(d.L, d.p_c, d.p_i, d.p_e, P.geometry, P.identified, effects, direction=hold.direction,
                               measured=True, pressure_noise=d.membrane_noise())
    floor = float(np.sqrt(np.mean((truth - d.F) ** 2)))  # the injected model's own held-out error
    assert rmse < 1.3 * floor, (rmse, floor)


def bench_points(client, situation: str, size: int, seed: int):
    """A campaign of the independent bench (tests/support/bench.py) uploaded as its CSV file, read back:
    (the points of POST /forces with their times, the bench's truth)."""
    text, truth = bench.campaign(situation, size, seed)
    i = upload(client, text, name=f"{situation}-{size}-{seed}").json()["id"]
    data = client.get(f"/api/v1/datasets/{i}").json()["data"]
    return {k: data[k] for k in ("L", "p_c", "p_i", "p_e", "t")}, truth


def bench_model(truth: dict, effects: list) -> dict:
    g, q = truth["geometry_declared"], truth["params"]
    return {"model": "identified", "geometry": g, "identified": q, "effects": effects}


@pytest.mark.parametrize("situation", ["static_friction", "clean", "pauses"])
@pytest.mark.parametrize("size, seed", [(600, 0), (600, 1), (6000, 0)])
def test_forces_with_t_holds_friction_as_the_independent_bench_does(client, situation, size, seed):
    """POST /forces with a recorded series' times gives friction the direction the independent bench
    (tests/support/bench.py, its own protocol code) knows for each sample: the sign of the plate's last
    motion, kept through its dwells at the sweep ends (static_friction), the instants of its reversals
    (clean) and the pauses between levels (pauses), 0 before its first motion. Only where the plate has
    just started moving (less than 20 sigma_L = 0.1 mm, or under two sample periods, since it was last at
    rest) may the series not show it yet: there the endpoint still applies the whole friction, of either
    sign (0 before the first motion it shows). On static_friction, whose readings carry a 6 N friction held at rest, the endpoint's force is the
    bench's own true model at the recorded inputs."""
    points, truth = bench_points(client, situation, size, seed)
    a = truth["arrays"]
    F_fr = 6.0
    with_friction = client.post("/api/v1/forces", json=bench_model(truth, [{"name": "friction", "params": {
        "F_fr": F_fr}}]) | {"points": points})
    without = client.post("/api/v1/forces", json=bench_model(truth, []) | {"points": points})
    assert with_friction.status_code == without.status_code == 200, (with_friction.text, without.text)
    direction = (np.asarray(with_friction.json()["F"]) - np.asarray(without.json()["F"])) / F_fr
    starting = (a["v"] != 0) & (a["travel"] < np.maximum(20 * bench.NOISE["L_m"],
                                                          2 * np.abs(a["v"]) * truth["protocol"]["sample_period_s"]))
    assert starting.sum() <= 4 * truth["protocol"]["sweeps"]
    assert_allclose(direction[~starting], a["last_sign"][~starting], rtol=0, atol=1e-9)
    seen = np.flatnonzero(~starting & (a["last_sign"] != 0))[0]  # the first motion the series shows
    assert_allclose(np.abs(direction[starting & (np.arange(direction.size) > seen)]), 1.0, rtol=0, atol=1e-9)
    assert np.all(np.isin(direction[:seen], (0.0, 1.0, -1.0)))
    at_rest = a["v"] == 0
    assert at_rest.sum() > (2 * truth["protocol"]["sweeps"] if situation == "static_friction" else 0)
    if situation == "static_friction":
        F_true = a["F_model_at_recorded"]
        assert truth["effects"]["static_friction"]["F_fr_N"] == F_fr
        assert_allclose(np.asarray(with_friction.json()["F"])[~starting], F_true[~starting], rtol=1e-6, atol=1e-6)


@pytest.mark.slow  # a loop of several seconds
def test_a_loop_model_with_a_lagging_reading_needs_the_times_and_then_predicts_what_the_loop_reported(client):
    """A bench whose load cell lags (tau = 0.5 s, simulated by the bench) swept at 1 and 3 mm/s: the
    loop's `model` names load_cell_lag. Through /forces with the held-out series' times it gives the
    loop's own held-out RMSE; without the times it is a 422 that names `points.t` and says why."""
    bench = {"force_lag": 0.5, "speeds": (1e-3, 3e-3)}
    train = bm.synthetic_campaign(P.geometry, P.identified, seed=31, **bench)[0]
    hold = bm.synthetic_campaign(P.geometry, P.identified, seed=32, **bench)[0]
    ids = [upload(client, dataset_csv(d), name=n).json()["id"] for d, n in ((train, "train"), (hold, "hold"))]
    loop = client.post("/api/v1/identified/loop", json={"geometry": P.geometry.as_dict(), "dataset_id": ids[0],
                                                        "heldout_dataset_id": ids[1]}).json()
    assert [e["name"] for e in loop["model"]["effects"]] == ["load_cell_lag"], loop["model"]
    data = client.get(f"/api/v1/datasets/{ids[1]}").json()["data"]
    points = {k: data[k] for k in ("L", "p_c", "p_i", "p_e", "t")}
    f = client.post("/api/v1/forces", json=loop["model"] | {"geometry": P.geometry.as_dict(), "points": points})
    assert f.status_code == 200, f.text
    rmse = float(np.sqrt(np.mean((np.asarray(f.json()["F"]) - np.asarray(data["F"])) ** 2)))
    assert rmse == pytest.approx(loop["heldout"]["after"]["rmse"], rel=1e-9)
    no_t = {k: data[k] for k in ("L", "p_c", "p_i", "p_e")}
    r = client.post("/api/v1/forces", json=loop["model"] | {"geometry": P.geometry.as_dict(), "points": no_t})
    body = assert_error_names(r, "points.t")
    assert "load_cell_lag" in str(body) and "time" in str(body)
    # what the actuator itself does (measured false) has no lag and needs no times
    a = client.post("/api/v1/forces", json=loop["model"] | {"geometry": P.geometry.as_dict(), "points": no_t,
                                                            "measured": False})
    assert a.status_code == 200


def test_an_upload_with_several_bad_lines_names_each_and_stores_nothing(client):
    lines = ["t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N"] + [f"{0.1 * k:.1f},80,0,75,75,{100 + k}" for k in range(20)]
    lines[4] = "0.3,80,0,75,75,oops"
    lines[9] = "0.8,80,0,75"
    lines[15] = "1.4,-5,0,75,75,114"
    r = upload(client, "\n".join(lines) + "\n")
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert detail[0]["msg"].startswith("3 lines cannot be read: line 5, column 'F_N'"), detail[0]
    assert [d["loc"][:2] for d in detail[1:]] == [["body", "line 5"], ["body", "line 10"], ["body", "line 16"]]
    assert client.get("/api/v1/datasets").json() == []


def test_a_loop_over_the_request_budget_says_whose_limit_it_is_not_the_data_s(db_path, friction_data):
    """The budget is the server's limit on one request: the answer says so and points to the job route,
    instead of asking for fewer samples of an ordinary campaign."""
    from fastapi.testclient import TestClient

    from app.main import create_app
    from app.settings import Settings

    with TestClient(create_app(Settings(database=db_path, max_compute_seconds=0.001))) as c:
        dataset = upload(c, dataset_csv(friction_data)).json()["id"]
        r = c.post("/api/v1/identified/loop", json={"dataset_id": dataset, "geometry": P.geometry.as_dict()})
    assert r.status_code == 422
    msg = r.json()["detail"][0]["msg"]
    assert "more than its budget of 0.001 s" in msg and "not a fault of the input" in msg, msg
    assert "POST /api/v1/loops" in msg and "fewer samples" not in msg, msg
