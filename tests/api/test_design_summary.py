"""GET /api/v1/designs/{id}/summary and /report: a saved design's figures, checked against closed
forms and against the endpoints they summarise (the independent path)."""

import html
import json
import math
import re
import sqlite3

import pytest
from numpy.testing import assert_allclose

import bifac3_model as bm
from bifac3_model.model.geometry import inverse_sinc, membrane_sag

from ..helpers import unsettled_step_in
from .conftest import assert_error_names

P = 150e3
REQUIREMENTS = {"tensile_force": 300.0, "stroke": 0.012, "compressive_force": 200.0,
                "compression_mode": "compression_a", "supply_pressure": P}


def _save(client, name, content) -> str:
    r = client.post("/api/v1/designs", json={"name": name, "content": content})
    assert r.status_code == 201, r.text
    return r.json()["id"]


@pytest.fixture
def sized(client, geometry):
    """The prototype with the requirements: 300 N pull over 12 mm, 200 N push (compression A), 150 kPa."""
    design_id = _save(client, "prototype, 300 N over 12 mm",
                      {"rapid": REQUIREMENTS, "detailed": {"geometry": geometry, "pressures": [P]}})
    r = client.get(f"/api/v1/designs/{design_id}/summary")
    assert r.status_code == 200, r.text
    return r.json()


def test_summary_of_the_sized_prototype(sized, geometry):
    s = sized
    assert s["name"] == "prototype, 300 N over 12 mm" and s["version"] == 1
    assert re.fullmatch(r"\d+\.\d+.*", s["model_version"])
    assert s["geometry"] == geometry and s["requirements"]["tensile_force"] == 300.0
    assert s["check"]["pass"] is True
    assert {c["name"] for c in s["check"]["criteria"]} == {"tensile_force", "compressive_force", "valid_over_stroke"}
    assert s["check_identified"] is not None and s["check_identified"]["criteria"]
    # compression A pushes with the intermediate membrane's disc, pi r_i^2 p, at every length (eq. 16)
    assert s["forces"]["compression_mode"] == "compression_a" and s["forces"]["pressure"] == P
    assert_allclose(s["forces"]["min_compressive"], math.pi * geometry["r_i"] ** 2 * P, rtol=1e-12)
    assert 300.0 < s["forces"]["min_tensile"] < math.pi * geometry["r_e"] ** 2 * P
    # L_max = 0.95 L_f; the diameter 2 (r_e + R (1 - cos phi)) at L_min = L_max - stroke, R = L_fe / (2 phi)
    L_f = geometry["L_fc"]
    assert_allclose(s["envelope"]["length"], 0.95 * L_f, rtol=1e-12)
    L_min = 0.95 * L_f - 0.012
    phi = float(inverse_sinc(L_min / geometry["L_fe"]))
    assert_allclose(math.sin(phi) / phi, L_min / geometry["L_fe"], rtol=1e-12)
    bulge = geometry["L_fe"] / (2 * phi) * (1 - math.cos(phi))
    assert_allclose(s["envelope"]["outer_diameter"], 2 * (geometry["r_e"] + bulge), rtol=1e-12)
    assert_allclose(float(membrane_sag(phi, geometry["L_fe"])), bulge, rtol=1e-12)
    # the ideal tension force vanishes at the end of the stroke (it is proportional to p)
    end = L_f - s["stroke"]
    assert 0.0 < s["stroke"] < L_f
    assert abs(float(bm.ideal_force(end, *bm.mode_pressures("tension", P), bm.PROTOTYPE.geometry))) < 1e-6
    assert s["steps"]["pressure"] == P
    assert_allclose(s["steps"]["L"], 0.95 * L_f - 0.006, rtol=1e-12)  # the middle of the stroke
    json.dumps(s, allow_nan=False)  # finite numbers or null


@pytest.mark.parametrize("mode", ["tension", "compression_a", "compression_b"])
def test_the_steps_are_those_of_the_step_endpoint(client, sized, geometry, mode):
    r = client.post("/api/v1/identified/step", json={"preset": "prototype", "geometry": geometry, "mode": mode,
                                                      "supply_pressure": P, "L": sized["steps"]["L"]})
    assert r.status_code == 200, r.text
    assert_allclose(sized["steps"]["t99"][mode], r.json()["t99"], rtol=1e-12)
    assert_allclose(sized["steps"]["F_final"][mode], r.json()["F_final"], rtol=1e-12)
    step_codes = {w["code"] for w in r.json()["warnings"]}
    assert step_codes <= {w["code"] for w in sized["warnings"]}


def test_the_checks_are_those_of_the_check_endpoint(client, sized, geometry):
    for key, model in (("check", "ideal"), ("check_identified", "identified")):
        r = client.post("/api/v1/detailed/check", json={"geometry": geometry, "requirements": REQUIREMENTS,
                                                         "model": model})
        assert r.status_code == 200, r.text
        assert sized[key] == r.json()


def test_a_design_without_requirements(client, geometry):
    design_id = _save(client, "no requirements", {"detailed": {"geometry": geometry, "pressures": [75e3]},
                                                  "results": {"state": {"identified": {"step_pressure": 100e3,
                                                                                       "step_x": 0.84}}}})
    s = client.get(f"/api/v1/designs/{design_id}/summary").json()
    assert s["requirements"] is None and s["check"] is None and s["check_identified"] is None
    assert s["forces"] is None
    assert any("no requirements" in n for n in s["notes"])
    assert any("prototype's" in n for n in s["notes"])  # no identified parameters saved
    # the steps where the dashboard saves them: step_pressure, step_x L_f
    assert s["steps"]["pressure"] == 100e3
    assert_allclose(s["steps"]["L"], 0.84 * geometry["L_fc"], rtol=1e-12)
    # the envelope over the working range: up to 0.95 L_f
    assert_allclose(s["envelope"]["length"], 0.95 * geometry["L_fc"], rtol=1e-12)


def test_a_design_with_only_a_preset_uses_its_geometry_and_table_1_defaults(client, geometry):
    design_id = _save(client, "preset only", {"identified": {"preset": "prototype"}})
    s = client.get(f"/api/v1/designs/{design_id}/summary").json()
    assert s["geometry"] == geometry
    assert s["steps"]["pressure"] == 75e3
    assert_allclose(s["steps"]["L"], 0.88 * geometry["L_fc"], rtol=1e-12)
    # Table 1 (the paper's simulations of the prototype at 75 kPa, 0.88 L_f): 56, 42, 57 ms
    assert_allclose([s["steps"]["t99"][m] for m in ("tension", "compression_a", "compression_b")],
                    [0.056, 0.042, 0.057], rtol=0.1)
    assert not any("prototype's" in n for n in s["notes"])  # the preset's are the design's own


def test_a_design_with_no_geometry_is_refused_naming_the_field(client):
    design_id = _save(client, "empty", {"notes": "nothing yet"})
    for what in ("summary", "report"):
        body = assert_error_names(client.get(f"/api/v1/designs/{design_id}/{what}"), "content.detailed")
        assert body["detail"][0]["loc"] == ["content", "detailed"]
        assert "geometry" in body["detail"][0]["msg"]


def test_unknown_design(client):
    for what in ("summary", "report"):
        assert_error_names(client.get(f"/api/v1/designs/no-such-id/{what}"), "id", status=404)


def _corrupt(db_path, design_id, edit):
    with sqlite3.connect(db_path) as conn:
        content = json.loads(conn.execute("SELECT content FROM designs WHERE id = ?", (design_id,)).fetchone()[0])
        edit(content)
        conn.execute("UPDATE designs SET content = ? WHERE id = ?", (json.dumps(content), design_id))


@pytest.mark.parametrize(("edit", "field"), [
    (lambda c: c["detailed"]["geometry"].update(r_c=0.07), "r_c"),  # no longer a physical geometry
    (lambda c: c["rapid"].update(stroke=-1.0), "stroke"),
    (lambda c: c.update(results={"state": {"identified": {"step_pressure": "high"}}}), "step_pressure"),
    (lambda c: c.update(results={"state": {"supplyModel": {"supply_effects": [{"name": "warp", "params": {}}]}}}),
     "supply_effects"),
])
def test_stored_inputs_that_no_longer_validate_are_a_422_naming_the_field(client, db_path, geometry, edit, field):
    design_id = _save(client, "old", {"rapid": REQUIREMENTS, "detailed": {"geometry": geometry, "pressures": [P]}})
    _corrupt(db_path, design_id, edit)
    for what in ("summary", "report"):
        body = assert_error_names(client.get(f"/api/v1/designs/{design_id}/{what}"), field)
        assert body["detail"][0]["loc"][0] == "content"


def test_report_escapes_what_the_user_typed(client, geometry):
    name = '<a href="https://evil.example/x">x</a>'
    notes = "</script><script>alert(1)</script> <!-- & more"
    design_id = _save(client, name, {"rapid": REQUIREMENTS, "detailed": {"geometry": geometry, "pressures": [P]},
                                     "notes": notes})
    r = client.get(f"/api/v1/designs/{design_id}/report")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    page = r.text
    assert "&lt;a href=&quot;https://evil.example/x&quot;&gt;x&lt;/a&gt;" in page
    assert "<a href=\"https://evil.example" not in page and "<script>alert" not in page
    # one inline <script> element only, the data (the page runs under script-src 'self')
    scripts = re.findall(r"<script\b([^>]*)>(.*?)</script>", page, re.DOTALL)
    inline = [(attrs, text) for attrs, text in scripts if "src=" not in attrs]
    assert [attrs for attrs, _ in inline] == [' type="application/json" id="report-data"']
    data = json.loads(inline[0][1])
    assert set(data["steps"]) == {"tension", "compression_a", "compression_b"}
    assert_allclose(data["characteristics"]["curves"]["compression_a"][0]["F"],
                    -math.pi * geometry["r_i"] ** 2 * P, rtol=1e-12)
    # the export to reproduce it, escaped in a <pre>, reads back as the design
    pre = re.search(r'<pre class="inputs">(.*?)</pre>', page, re.DOTALL).group(1)
    exported = json.loads(html.unescape(pre))
    assert exported["name"] == name and exported["content"]["notes"] == notes
    for asset in ("/vendor/plotly.min.js", "/js/report.js", "/css/report.css"):
        assert f'"{asset}"' in page
        assert client.get(asset).status_code == 200, asset


def test_report_lists_the_failed_criteria_and_the_warnings(client, geometry):
    content = {"rapid": REQUIREMENTS | {"tensile_force": 5000.0, "stroke": 0.030}, "identified": {"preset": "prototype"},
               "detailed": {"geometry": geometry, "pressures": [P]}}
    design_id = _save(client, "too strong", content)
    s = client.get(f"/api/v1/designs/{design_id}/summary").json()
    assert s["check"]["pass"] is False
    # 0.95 L_f - 30 mm = 51.3 mm < 2/pi L_f = 54.5 mm: the external membrane passes a half circle
    assert 0.95 * geometry["L_fc"] - 0.030 < 2 / math.pi * geometry["L_fc"]
    assert "phi_past_half_circle" in {w["code"] for w in s["warnings"]}
    page = client.get(f"/api/v1/designs/{design_id}/report").text
    assert "<strong>FAIL</strong>: tensile force over the stroke, model valid over the stroke." in page
    assert "<code>phi_past_half_circle</code>" in page
    lo, hi = next(w for w in s["warnings"] if w["code"] == "phi_past_half_circle")["ranges"][0]
    assert f"{lo * 1e3:.4g}–{hi * 1e3:.4g} mm" in page  # ranges in mm


def test_report_under_a_root_path(db_path, geometry):
    import warnings

    from app.main import create_app
    from app.settings import Settings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from fastapi.testclient import TestClient
    with TestClient(create_app(Settings(database=db_path, root_path="/bifac3"))) as c:
        design_id = _save(c, "behind a proxy", {"detailed": {"geometry": geometry, "pressures": [P]}})
        page = c.get(f"/api/v1/designs/{design_id}/report").text
    assert 'src="/bifac3/js/report.js"' in page and 'href="/bifac3/css/report.css"' in page


def test_a_step_that_does_not_settle_is_null_with_a_note(client, geometry, monkeypatch):
    unsettled_step_in(monkeypatch, "tension")
    design_id = _save(client, "slow", {"rapid": REQUIREMENTS, "detailed": {"geometry": geometry, "pressures": [P]}})
    s = client.get(f"/api/v1/designs/{design_id}/summary").json()
    assert s["steps"]["t99"]["tension"] is None and s["steps"]["F_final"]["tension"] is None
    assert s["steps"]["t99"]["compression_a"] > 0
    assert any("tension step" in n and "not settled" in n for n in s["notes"])
    page = client.get(f"/api/v1/designs/{design_id}/report").text
    data = json.loads(re.search(r'id="report-data">(.*?)</script>', page, re.DOTALL).group(1))
    assert set(data["steps"]) == {"compression_a", "compression_b"}  # the plot draws those that settled
    assert "did not settle" in page
