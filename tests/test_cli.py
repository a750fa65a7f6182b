import json

import httpx
import pytest

import bifac3_model as bm
from app.cli import main
from benchmarks.serverproc import start_app
from bifac3_model.effects import Effect

from .helpers import dataset_csv


def test_bifac3_serve_starts_and_answers(tmp_path):
    proc, url = start_app(["app.cli", "serve"], str(tmp_path / "db.sqlite3"), capture=True,
                          env={"PATH": "/usr/bin:/bin"})
    try:
        assert httpx.get(url + "/api/v1/health", timeout=2).json() == {"status": "ok"}
        assert "BiFAC3" in httpx.get(url + "/", timeout=2).text
    finally:
        proc.terminate()
        proc.wait(10)


def run_json(capsys, *argv):
    assert main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_size_same_numbers_as_the_api(capsys, client_factory):
    out = run_json(capsys, "size", "--tensile-force", "500", "--stroke", "15", "--compressive-force", "300",
                   "--pressure", "300")
    api = client_factory().post("/api/v1/rapid/size", json={"tensile_force": 500, "stroke": 0.015,
                                                            "compressive_force": 300, "supply_pressure": 3e5}).json()
    assert out["recommendation"] == api["recommendation"]


def test_step_and_characteristics(capsys):
    out = run_json(capsys, "step", "--mode", "tension", "--pressure", "75", "--length", str(0.88 * 85.6))
    assert abs(out["t99"] / 0.056 - 1) < 0.05
    main(["step", "--mode", "tension", "--pressure", "75", "--length", "75.3"])
    assert "t99 =" in capsys.readouterr().out
    ch = run_json(capsys, "characteristics", "--pressure", "75", "--pressure", "150")
    assert len(ch["curves"]["tension"]) == 2 and ch["stroke"] > 0


def test_simulate(capsys):
    out = run_json(capsys, "simulate", "--mass", "5", "--damping", "2000", "--force", "200", "--supply", "i=75@0.01",
                   "--supply", "e=75@0.01", "--length", "75", "--duration", "0.3")
    assert abs(out["F"][-1] - 200) < 5


@pytest.fixture
def campaign_csv(tmp_path):
    P = bm.PROTOTYPE
    d, _ = bm.synthetic_campaign(P.geometry, P.identified, [Effect("friction", (15.0,))], seed=1)
    path = tmp_path / "bench.csv"
    path.write_text(dataset_csv(d))
    geometry = tmp_path / "g.json"
    geometry.write_text(json.dumps(P.geometry.as_dict()))
    return path, geometry


def test_loop_cli_prints_the_report_and_its_json(capsys, campaign_csv, tmp_path):
    data, geometry = campaign_csv
    html = tmp_path / "report.html"
    assert main(["loop", str(data), "--geometry", str(geometry), "--html", str(html)]) == 0
    text = capsys.readouterr().out
    assert "added friction" in text and "held-out" in text and "rejected" in text
    assert "Effects added" in html.read_text()
    out = run_json(capsys, "loop", str(data), "--geometry", str(geometry))
    assert [e["name"] for e in out["effects"]] == ["friction"]
    assert out["model"]["effects"][0]["name"] == "friction"


def test_fit_cli(capsys, campaign_csv):
    data, geometry = campaign_csv
    out = run_json(capsys, "fit", str(data), "--geometry", str(geometry), "--sequential")
    assert abs(out["params"]["k"] - 7800) < 300


def test_bad_input_is_an_error_message_not_a_traceback(capsys, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,L_mm\n1,2\n")
    with pytest.raises(SystemExit, match="missing column"):
        main(["loop", str(bad)])
    assert main(["size", "--tensile-force", "500", "--stroke", "-1", "--pressure", "300"]) == 2
    assert "stroke" in capsys.readouterr().err


def test_export(capsys, tmp_path, client_factory):
    db = str(tmp_path / "e.sqlite3")
    c = client_factory(db)
    d = c.post("/api/v1/designs", json={"name": "exported", "content": {"notes": "n"}}).json()
    out = tmp_path / "d.json"
    assert main(["export", d["id"], "--database", db, "-o", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["format"] == "bifac3-design" and doc["name"] == "exported"


def test_every_command_has_help(capsys):
    for cmd in ("serve", "size", "characteristics", "step", "simulate", "fit", "loop", "export"):
        with pytest.raises(SystemExit) as exc:
            main([cmd, "--help"])
        assert exc.value.code == 0
        assert "usage: bifac3 " + cmd in capsys.readouterr().out
