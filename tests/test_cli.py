import importlib.metadata
import json
import re
import socket
import sqlite3
import sys
import tomllib
from pathlib import Path

import httpx
import numpy as np
import plotly
import pytest
import sqlalchemy
from numpy.testing import assert_allclose

import app.serve
import app.settings
import bifac3_model as bm
from app.cli import build_parser, main, serve_banner
from app.csv_import import parse_csv
from app.settings import Settings
from app.store import designs, metadata
from bifac3_model.model.effects import Effect
from tests.support.servers import free_port, start_app

from .helpers import dataset_csv

P = bm.PROTOTYPE
# The prototype of section 6 of the paper, typed by hand in both units (not read from the code).
PROTOTYPE_M = {"r_e": 0.0658, "r_i": 0.0601, "r_c": 0.0501, "L_fe": 0.0856, "L_fc": 0.0856}
PROTOTYPE_MM = {"r_e": 65.8, "r_i": 60.1, "r_c": 50.1, "L_fe": 85.6, "L_fc": 85.6}


@pytest.mark.slow  # a real server
def test_bifac3_serve_starts_answers_and_says_where(tmp_path):
    db = str(tmp_path / "db.sqlite3")
    proc, url = start_app(["app.cli", "serve"], db, capture=True, env={"PATH": "/usr/bin:/bin"})
    try:
        assert httpx.get(url + "/api/v1/health", timeout=60).json() == {"status": "ok"}
        assert "BiFAC3" in httpx.get(url + "/", timeout=60).text
    finally:
        proc.terminate()
        out = proc.communicate(timeout=60)[0]
    lines = out.splitlines()
    banner = [line for line in lines if line.startswith("bifac3: ")]
    assert f"bifac3: database {db} (from BIFAC3_DATABASE)" in banner, out
    assert any(line.endswith(f" {url}/") and "dashboard" in line for line in banner), out
    assert any(line.endswith(f" {url}/docs") and "API" in line for line in banner), out
    started = next(i for i, line in enumerate(lines) if "Uvicorn running" in line or "Started server" in line)
    assert all(lines.index(line) < started for line in banner), "printed before serving"


@pytest.mark.parametrize("host", ["0.0.0.0", "::"])
def test_serve_banner_all_interfaces_and_masked_password(host):
    lines = serve_banner(host, 8123, "postgresql+psycopg://alice:s3cret@db.example:5432/bifac3",
                         from_environment=True)
    text = "\n".join(lines)
    assert "all interfaces" in text and f"({host})" in text
    assert any(line.endswith(" http://127.0.0.1:8123/") for line in lines), text
    assert any(line.endswith(" http://127.0.0.1:8123/docs") for line in lines), text
    assert "s3cret" not in text and "alice" in text and "db.example:5432/bifac3" in text


def test_serve_help_describes_every_option_and_the_environment(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["serve", "--help"])
    assert exc.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    serve = build_parser()._subparsers._group_actions[0].choices["serve"]
    options = {a.option_strings[-1]: a for a in serve._actions if a.option_strings and a.dest != "help"}
    assert set(options) == {"--host", "--port", "--workers", "--no-access-log"}
    for option, action in options.items():
        assert action.help, option
        assert " ".join((action.help % {"default": action.default}).split()) in text, option
    for option, default in (("--host", "127.0.0.1"), ("--port", "8000"), ("--workers", "1")):
        assert f"(default: {default})" in " ".join((options[option].help % {"default": default}).split())
    for variable in ("BIFAC3_DATABASE", "BIFAC3_ROOT_PATH", "BIFAC3_CORS_ORIGINS", "BIFAC3_MAX_BODY_BYTES",
                     "BIFAC3_MAX_HEAVY_REQUESTS"):
        assert variable in text, variable


def run_json(capsys, *argv):
    assert main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_size_same_numbers_as_the_api(capsys, client_factory):
    out = run_json(capsys, "size", "--tensile-force", "500", "--stroke", "15", "--compressive-force", "300",
                   "--pressure", "300")
    api = client_factory().post("/api/v1/rapid/size", json={"tensile_force": 500, "stroke": 0.015,
                                                            "compressive_force": 300, "supply_pressure": 3e5}).json()
    assert out["recommendation"] == api["recommendation"]


# Nothing can be feasible, from the simplified model's closed forms with r <= D/2 (the outer diameter
# is 2 (r + sag) >= 2 r):
# * compression A pushes with the central chamber on the plate, F = p pi r^2 (eq. 14), so at most p pi D^2/4;
# * tension (p_i = p_e = p, p_c = 0), eq. (12): F = 2 pi r L_f p cos(phi)/phi = 2 pi r p L cot(phi) with
#   sin(phi)/phi = L/L_f <= 0.95 over the stroke, so phi > 0.5 (sinc 0.5 = 0.959) and cot(phi) < 1/phi < 2:
#   F < 4 pi r p L_max <= 2 pi D p max_length.
D, MAX_LENGTH, PRESSURE = 0.050, 0.100, 100e3


@pytest.mark.parametrize("requirement, bound", [
    (["--tensile-force", "0", "--compressive-force"], PRESSURE * np.pi * D**2 / 4),
    (["--max-length", f"{MAX_LENGTH / 1e-3:g}", "--tensile-force"], 2 * np.pi * D * PRESSURE * MAX_LENGTH),
], ids=["compression A", "tension"])
def test_size_exits_1_when_nothing_is_feasible_and_says_why(capsys, requirement, bound):
    required = 20 * bound
    argv = ["size", *requirement, f"{required:.0f}", "--stroke", "10", "--pressure", f"{PRESSURE / 1e3:g}",
            "--max-diameter", f"{D / 1e-3:g}"]
    assert main(argv) == 1
    out = capsys.readouterr().out
    assert out.startswith("No actuator meets every requirement"), out
    assert any(why in out for why in ("force reaches at most", "outer diameter must be", "length must be")), out
    assert main([*argv, "--json"]) == 1
    assert json.loads(capsys.readouterr().out)["recommendation"] is None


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


def _geometry_arg(tmp_path, kind):
    if kind == "mm file":
        spec = json.dumps(PROTOTYPE_MM)
    elif kind == "m file, suffixed":
        spec = json.dumps({f"{k}_m": v for k, v in PROTOTYPE_M.items()})
    elif kind == "mixed units":
        spec = json.dumps({"r_e_mm": 65.8, "r_i": 60.1, "r_c_m": 0.0501, "L_fe": 85.6, "L_fc_mm": 85.6})
    else:
        return json.dumps(PROTOTYPE_MM)  # inline
    path = tmp_path / "g.json"
    path.write_text(spec)
    return str(path)


@pytest.mark.parametrize("kind", ["mm file", "m file, suffixed", "mixed units", "inline JSON"])
def test_geometry_in_mm_or_with_suffixes_is_the_preset(capsys, client_factory, tmp_path, kind):
    out = run_json(capsys, "characteristics", "--pressure", "75", "--geometry", _geometry_arg(tmp_path, kind))
    api = client_factory().post("/api/v1/detailed/characteristics",
                                json={"geometry": PROTOTYPE_M, "pressures": [75e3]}).json()
    assert_allclose(out["stroke"], api["stroke"], rtol=1e-9)
    for mode in ("tension", "compression_a", "compression_b"):
        assert_allclose(out["curves"][mode][0]["F"], api["curves"][mode][0]["F"], rtol=1e-9, atol=1e-9)
    ident = run_json(capsys, "step", "--geometry", _geometry_arg(tmp_path, kind), "--mode", "tension",
                     "--pressure", "75", "--length", "75.3")
    preset = client_factory().post("/api/v1/identified/step", json={"preset": "prototype", "mode": "tension",
                                                                     "supply_pressure": 75e3, "L": 0.0753}).json()
    assert_allclose(ident["F_final"], preset["F_final"], rtol=1e-9)


def test_geometry_in_metres_without_suffix_is_refused(capsys, tmp_path):
    path = tmp_path / "si.json"
    path.write_text(json.dumps(PROTOTYPE_M))  # what the API gives: SI, bare keys
    assert main(["loop", "no-need-to-read.csv", "--geometry", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: --geometry")
    assert "metres" in err and "r_e_m" in err and "mm" in err


@pytest.fixture
def campaign_csv(tmp_path):
    d, _ = bm.synthetic_campaign(P.geometry, P.identified, [Effect("friction", (15.0,))], seed=1)
    path = tmp_path / "bench.csv"
    path.write_text(dataset_csv(d))
    geometry = tmp_path / "g.json"
    geometry.write_text(json.dumps({f"{k}_m": v for k, v in P.geometry.as_dict().items()}))
    return path, geometry


def test_loop_cli_prints_the_report_and_its_json(capsys, campaign_csv, tmp_path):
    data, geometry = campaign_csv
    html = tmp_path / "report.html"
    assert main(["loop", str(data), "--geometry", str(geometry), "--html", str(html)]) == 0
    text = capsys.readouterr().out
    assert "added friction" in text and "held-out" in text and "rejected" in text
    F_fr = re.search(r"added friction: F_fr = ([-\d.]+) \+- [\d.e-]+ N\n", text)
    assert F_fr and abs(float(F_fr.group(1)) - 15) < 1.5, text
    assert "Effects added" in html.read_text()
    out = run_json(capsys, "loop", str(data), "--geometry", str(geometry))
    assert [e["name"] for e in out["effects"]] == ["friction"]
    assert out["model"]["effects"][0]["name"] == "friction"


def test_loop_cli_draws_a_progress_bar_on_standard_error(capsys, campaign_csv):
    data, geometry = campaign_csv
    assert main(["loop", str(data), "--geometry", str(geometry), "--progress"]) == 0
    captured = capsys.readouterr()
    bars = [line for line in captured.err.splitlines() if line.startswith("[")]
    assert len(bars) >= 5 and bars[-1].startswith("[" + "#" * 20 + "] 100 % done"), captured.err
    fractions = [int(re.search(r"\] +(\d+) %", b).group(1)) for b in bars]
    assert fractions == sorted(fractions) and "round 1" in captured.err
    assert "[" not in captured.out.splitlines()[0]  # the report itself stays on standard output


def test_fit_cli(capsys, campaign_csv):
    data, geometry = campaign_csv
    out = run_json(capsys, "fit", str(data), "--geometry", str(geometry), "--sequential")
    assert abs(out["params"]["k"] - 7800) < 300
    assert main(["fit", str(data), "--geometry", str(geometry), "--sequential"]) == 0
    text = capsys.readouterr().out
    k = re.search(r"^k += +([\d.]+) \+- [\d.e-]+ N/mm$", text, re.M)  # 7800 N/m is 7.8 N/mm
    c_e = re.search(r"^c_e += +([\d.]+) \+- [\d.e-]+ deg$", text, re.M)  # 6.5 degrees in the preset
    assert k and abs(float(k.group(1)) - 7.8) < 0.3, text
    assert c_e and abs(float(c_e.group(1)) - 6.5) < 0.5, text


BAD_CSV = "t_s,L_mm\n1,2\n"


@pytest.mark.parametrize("argv, names", [
    (["characteristics", "--preset", "nope", "--pressure", "75"], "--preset"),
    (["step", "--preset", "nope", "--mode", "tension", "--pressure", "75", "--length", "75"], "--preset"),
    (["size", "--tensile-force", "500", "--stroke", "-1", "--pressure", "300"], "--stroke"),
    (["size", "--tensile-force", "500", "--stroke", "15", "--pressure", "0"], "--pressure"),
    (["size", "--tensile-force", "abc", "--stroke", "15", "--pressure", "300"], "--tensile-force"),
    (["size", "--stroke", "15", "--pressure", "300"], "--tensile-force"),
    (["characteristics", "--pressure", "0"], "--pressure"),
    (["characteristics", "--pressure", "75", "--points", "3"], "--points"),
    (["step", "--mode", "tension", "--pressure", "75", "--length", "200"], "--length"),
    (["simulate", "--mass", "5", "--length", "75", "--supply", "e=abc"], "--supply"),
    (["simulate", "--mass", "5", "--length", "75", "--supply", "x=75"], "--supply"),
    (["simulate", "--mass", "-1", "--length", "75"], "--mass"),
    (["simulate", "--mass", "5", "--length", "75", "--duration", "100"], "--duration"),
    (["characteristics", "--pressure", "75", "--geometry", '{"r_e": 65.8,'], "--geometry"),
    (["characteristics", "--pressure", "75", "--geometry", "{TMP}/missing.json"], "--geometry"),
    (["characteristics", "--pressure", "75", "--geometry", '{"r_e": 65.8, "r_i": 60.1, "r_c": 50.1, "L_fe": 85.6}'],
     "--geometry"),
    (["characteristics", "--pressure", "75", "--geometry",
      '{"r_e": 65.8, "r_i": 60.1, "r_c": 50.1, "L_fe": 85.6, "L_fc": 85.6, "r_x": 1}'], "--geometry r_x"),
    (["characteristics", "--pressure", "75", "--geometry",
      '{"r_e": "big", "r_i": 60.1, "r_c": 50.1, "L_fe": 85.6, "L_fc": 85.6}'], "--geometry r_e"),
    (["characteristics", "--pressure", "75", "--geometry",
      '{"r_e_ft": 1, "r_i": 60.1, "r_c": 50.1, "L_fe": 85.6, "L_fc": 85.6}'], "--geometry r_e_ft"),
    (["characteristics", "--pressure", "75", "--geometry",
      '{"r_e": 65.8, "r_i": 70, "r_c": 50.1, "L_fe": 85.6, "L_fc": 85.6}'], "--geometry r_i"),
    (["characteristics", "--pressure", "75", "--geometry",
      '{"r_e": 0.05, "r_i": 60.1, "r_c": 50.1, "L_fe": 85.6, "L_fc": 85.6}'], "--geometry r_e"),
    (["loop", "{TMP}/missing.csv"], "missing.csv"),
    (["fit", "{TMP}/bad.csv"], "bad.csv"),
    (["loop", "{TMP}/good.csv", "--heldout", "{TMP}/missing.csv"], "--heldout"),
    (["synth", "--effect", "nope=1"], "--effect"),
    (["synth", "--effect", "friction=1,2"], "--effect friction"),
    (["synth", "--effect", "friction=abc"], "--effect friction"),
    (["synth", "--effect", "friction=1e9"], "--effect friction"),
    (["synth", "--k", "-1"], "--k"),
    (["synth", "--noise-force", "-1"], "--noise-force"),
    (["synth", "--pressure", "-5"], "--pressure"),
    (["synth", "--mode", "sideways"], "--mode"),
    (["export", "no-such-id", "--database", "{TMP}/e.sqlite3"], "--database"),
])
def test_errors_are_one_line_naming_the_option(capsys, tmp_path, argv, names):
    (tmp_path / "bad.csv").write_text(BAD_CSV)
    (tmp_path / "good.csv").write_text(dataset_csv(bm.synthetic_campaign(P.geometry, P.identified)[0]))
    argv = [a.replace("{TMP}", str(tmp_path)) for a in argv]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert err.startswith("error: ") and names in err, err
    assert "Traceback" not in err and "pydantic.dev" not in err, err


def test_bad_csv_names_the_file_and_the_problem(capsys, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text(BAD_CSV)
    assert main(["loop", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "missing column" in err and "p_c_<unit>" in err


def test_synth_then_loop_finds_the_friction_put_in(capsys, tmp_path):
    path = tmp_path / "bench.csv"
    assert main(["synth", "--effect", "friction=15", "-o", str(path)]) == 0
    assert str(path) in capsys.readouterr().out
    out = run_json(capsys, "loop", str(path), "--preset", "prototype")
    assert [e["name"] for e in out["effects"]] == ["friction"]
    F_fr, se = out["effects"][0]["params"]["F_fr"], out["effects"][0]["stderr"]["F_fr"]
    assert 0 < se < 1 and abs(F_fr - 15) <= 3 * se, (F_fr, se)


def test_synth_writes_the_synthetic_campaign_in_engineering_units(capsys, tmp_path):
    path = tmp_path / "bench.csv"
    argv = ["synth", "--k", "8", "--c-m", "4", "--c-e", "5", "--c-c", "12", "--noise-force", "1",
            "--noise-length", "0.01", "--noise-pressure", "0.1", "--pressure", "30", "--pressure", "60",
            "--mode", "tension", "--mode", "compression_b", "--seed", "3",
            "--effect", "pressure_sensor_c=1.5,0.02", "--effect", "nonlinear_stiffness=0.02"]
    assert main([*argv, "-o", str(path)]) == 0
    capsys.readouterr()
    # the same in SI, typed by hand: 8 N/mm, 4 mm, 5 and 12 deg, 10 um, 0.1 kPa, 1.5 kPa, 0.02 N/mm^3
    expected, _ = bm.synthetic_campaign(
        P.geometry, bm.IdentifiedParameters(k=8000.0, c_m=0.004, c_e=np.radians(5), c_c=np.radians(12)),
        [Effect("pressure_sensor_c", (1500.0, 0.02)), Effect("nonlinear_stiffness", (2e7,))],
        pressures=(30e3, 60e3), modes=("tension", "compression_b"), noise=bm.Noise(F=1.0, L=1e-5, p=100.0), seed=3)
    text = path.read_text()
    assert text.startswith("t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N\n")
    got = parse_csv(text)
    for q in ("t", "L", "p_c", "p_i", "p_e", "F"):
        # 7 significant digits are printed: half a unit in the 7th digit is 5e-7 of the value
        assert_allclose(getattr(got, q), getattr(expected, q), rtol=5.0001e-7, atol=1e-12, err_msg=q)
    assert main(argv) == 0  # without -o: the same file on standard output
    assert capsys.readouterr().out == text


def test_synth_lists_the_effects_with_their_units(capsys):
    assert main(["synth", "--list-effects"]) == 0
    rows = {line.split()[0]: line for line in capsys.readouterr().out.splitlines() if line and line[0] != " "}
    assert "F_fr [N]" in rows["friction"]
    assert "k3 [N/mm^3]" in rows["nonlinear_stiffness"]
    for c in "cie":
        assert "offset [kPa], gain [-]" in rows[f"pressure_sensor_{c}"]
    assert "gain [-]" in rows["load_cell_gain"] and "offset [N]" in rows["load_cell_offset"]
    assert "k_ip [N/(mm kPa)]" in rows["intermediate_axial_stiffness"]
    assert "E_h [kPa]" in rows["circumferential_stretch"]


def test_export(capsys, tmp_path, client_factory):
    db = str(tmp_path / "e.sqlite3")
    c = client_factory(db)
    d = c.post("/api/v1/designs", json={"name": "exported", "content": {"notes": "n"}}).json()
    out = tmp_path / "d.json"
    assert main(["export", d["id"], "--database", db, "-o", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["format"] == "bifac3-design" and doc["name"] == "exported"


def test_report_writes_one_self_contained_file(capsys, tmp_path, client_factory, monkeypatch):
    db = str(tmp_path / "r.sqlite3")
    c = client_factory(db)
    name = '<a href="https://evil.example/x">x</a> & "co"'
    g = {"r_e": 0.0658, "r_i": 0.0601, "r_c": 0.0501, "L_fe": 0.0856, "L_fc": 0.0856}
    d = c.post("/api/v1/designs", json={"name": name, "content": {
        "rapid": {"tensile_force": 300.0, "stroke": 0.012, "compressive_force": 200.0, "supply_pressure": 150e3},
        "detailed": {"geometry": g, "pressures": [150e3]}}}).json()
    out = tmp_path / "f.html"
    assert main(["report", d["id"], "--database", db, "--out", str(out)]) == 0
    assert str(out) in capsys.readouterr().out
    page = out.read_text(encoding="utf-8")
    assert "&lt;a href=&quot;https://evil.example/x&quot;&gt;x&lt;/a&gt; &amp; &quot;co&quot;" in page
    assert '<a href="https://evil' not in page
    plotly_js = (Path(plotly.__file__).parent / "package_data" / "plotly.min.js").read_text(encoding="utf-8")
    assert f"<script>{plotly_js}</script>" in page  # inlined, not fetched
    assert not re.search(r"<(script|link)\b[^>]*\b(src|href)=", page)  # nothing to load
    module = re.search(r'<script type="module">(.*?)</script>', page, re.DOTALL).group(1)
    assert not re.search(r"^\s*(import|export)\b", module, re.MULTILINE)
    for name_ in ("function useUnits", "function detailedCurves", "function stepResponses", "drawReport()"):
        assert name_ in module, name_
    # the default file name: the design's name with anything but letters, digits, - and _ as _
    monkeypatch.chdir(tmp_path)
    assert main(["report", d["id"], "--database", db]) == 0
    assert (tmp_path / "_a_href__https___evil_example_x__x__a_____co_-report.html").is_file()
    code, _, err = _cli(capsys, ["report", "no-such-id", "--database", db])
    assert code == 2
    assert_one_line_error(err, "DESIGN")


def test_report_of_a_design_without_geometry_names_the_field(capsys, tmp_path, client_factory):
    db = str(tmp_path / "r.sqlite3")
    d = client_factory(db).post("/api/v1/designs", json={"name": "empty", "content": {}}).json()
    code, _, err = _cli(capsys, ["report", d["id"], "--database", db, "--out", str(tmp_path / "x.html")])
    assert code == 2 and err.count("\n") == 1 and "`content.detailed`" in err, err
    assert not (tmp_path / "x.html").exists()


def test_every_command_has_help(capsys):
    for cmd in ("serve", "size", "characteristics", "step", "simulate", "fit", "loop", "synth", "export", "report"):
        with pytest.raises(SystemExit) as exc:
            main([cmd, "--help"])
        assert exc.value.code == 0
        assert "usage: bifac3 " + cmd in capsys.readouterr().out


@pytest.mark.parametrize("command", ["fit", "loop"])
def test_a_transient_file_is_refused_by_fit_and_loop(capsys, tmp_path, command):
    path = tmp_path / "steps.csv"
    path.write_text(dataset_csv(bm.synthetic_transient_campaign(P.geometry, P.identified, P.supply,
                                                                reduced_lengths=(0.88,)), digits=7))
    assert main([command, str(path), "--preset", "prototype"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(path) in err and "3 runs" in err and "static campaign" in err, err


# --- edge cases of export, serve, simulate, the arguments, the supply loop and studies --------


def _cli(capsys, argv):
    """(exit code, stdout, stderr) of ``bifac3 ARGV``, argparse's own exits included."""
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(err: str, option: str) -> None:
    assert err.count("\n") == 1 and err.startswith(f"error: {option}: "), err
    for leak in ("Traceback", "http://", "https://", "sqlalche.me"):
        assert leak not in err, err


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir()}


@pytest.mark.parametrize("form", ["path", "sqlite URL"])
def test_export_never_creates_a_database(capsys, tmp_path, form):
    path = tmp_path / "none.sqlite3"
    code, _, err = _cli(capsys, ["export", "some-id", "--database",
                                 str(path) if form == "path" else f"sqlite:///{path}"])
    assert code == 2
    assert err == f"error: --database: no database at {path}\n"
    assert list(tmp_path.iterdir()) == []


def _rollback_journal_database(path: Path) -> str:
    """A bifac3 database as an older version made it (no WAL), with one design; its id."""
    engine = sqlalchemy.create_engine(f"sqlite:///{path}")
    metadata.create_all(engine)
    with engine.begin() as conn:
        conn.execute(designs.insert().values(id="d1", name="old", content='{"notes": "n"}', version=1,
                                             created_at="2024-01-01T00:00:00Z", updated_at="2024-01-01T00:00:00Z"))
    engine.dispose()
    assert sqlite3.connect(path).execute("PRAGMA journal_mode").fetchone() == ("delete",)
    return "d1"


def test_export_reads_the_database_without_changing_it(capsys, tmp_path):
    path = tmp_path / "db.sqlite3"
    design = _rollback_journal_database(path)
    before = _files(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    code, _, err = _cli(capsys, ["export", design, "--database", str(path), "-o", str(out / "d.json")])
    assert code == 0, err
    assert json.loads((out / "d.json").read_text())["name"] == "old"
    code, _, err = _cli(capsys, ["export", "no-such-id", "--database", str(path)])
    assert code == 2 and err == f"error: DESIGN: no design with id 'no-such-id' in {path}\n", err
    (out / "d.json").unlink()
    out.rmdir()
    assert _files(tmp_path) == before  # not switched to WAL, no -wal or -shm left behind


def test_export_of_a_file_that_is_not_a_database(capsys, tmp_path):
    path = tmp_path / "passwd"
    path.write_text("root:x:0:0:root:/root:/bin/bash\n")
    before = _files(tmp_path)
    code, _, err = _cli(capsys, ["export", "some-id", "--database", str(path)])
    assert code == 2
    assert_one_line_error(err, "--database")
    assert str(path) in err and "file is not a database" in err, err
    assert _files(tmp_path) == before


def test_export_of_a_sqlite_database_of_another_application(capsys, tmp_path):
    path = tmp_path / "other.sqlite3"
    sqlite3.connect(path).execute("CREATE TABLE t (x)").connection.close()
    code, _, err = _cli(capsys, ["export", "some-id", "--database", str(path)])
    assert code == 2
    assert_one_line_error(err, "--database")
    assert "not a bifac3 database" in err, err


def test_export_from_a_server_that_cannot_be_reached(capsys):
    pytest.importorskip("psycopg")
    url = f"postgresql+psycopg://bifac3@127.0.0.1:{free_port()}/bifac3"  # nothing listens there
    code, _, err = _cli(capsys, ["export", "some-id", "--database", url])
    assert code == 2
    assert_one_line_error(err, "--database")
    assert url in err and "Connection refused" in err, err


def test_export_without_the_database_driver(capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "psycopg", None)  # what `import psycopg` gives when it is not installed
    code, _, err = _cli(capsys, ["export", "some-id", "--database", "postgresql+psycopg://bifac3@db.example/bifac3"])
    assert code == 2
    assert_one_line_error(err, "--database")
    assert "driver is not installed" in err and "psycopg" in err and "bifac3[postgres]" in err, err


@pytest.mark.parametrize("from_environment, says", [
    (True, "(from BIFAC3_DATABASE)"), (False, "(the default; give --database or set BIFAC3_DATABASE)")])
def test_export_says_which_database_it_looked_in(capsys, monkeypatch, tmp_path, from_environment, says):
    path = tmp_path / "db.sqlite3"
    _rollback_journal_database(path)
    settings = (Settings(database=str(path)) if from_environment
                else Settings.model_construct(_fields_set=set(), database=str(path)))
    monkeypatch.setattr(app.settings, "get_settings", lambda: settings)
    code, _, err = _cli(capsys, ["export", "no-such-id"])
    assert code == 2
    assert err == f"error: DESIGN: no design with id 'no-such-id' in {path} {says}\n"
    path.unlink()
    code, _, err = _cli(capsys, ["export", "no-such-id"])
    assert code == 2
    assert err == f"error: --database: no database at {path} {says}\n"


@pytest.fixture
def served(monkeypatch):
    """Replaces the server by a recorder: what ``bifac3 serve`` would have served."""
    calls = []
    monkeypatch.setattr(app.serve, "serve", lambda *a, **kw: calls.append((a, kw)) or 0)
    return calls


@pytest.mark.parametrize("argv, option", [
    (["--port", "99999"], "--port"), (["--port", "65536"], "--port"), (["--port", "0"], "--port"),
    (["--port", "-1"], "--port"), (["--port", "http"], "--port"), (["--workers", "0"], "--workers"),
    (["--workers", "-2"], "--workers"),
])
def test_serve_refuses_a_bad_port_or_number_of_workers(capsys, served, argv, option):
    code, out, err = _cli(capsys, ["serve", *argv])
    assert code == 2 and served == [] and out == ""
    assert_one_line_error(err, option)


def test_serve_refuses_a_port_in_use(capsys, served):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        code, out, err = _cli(capsys, ["serve", "--port", str(port)])
    assert code == 2 and served == [] and out == ""
    assert_one_line_error(err, "--port")
    assert f"port {port}" in err and "in use" in err, err


def test_serve_refuses_a_port_out_of_range_when_called_directly():
    with pytest.raises(ValueError, match="port"):
        app.serve.serve("127.0.0.1", 70000)


@pytest.mark.parametrize("from_environment, says", [
    (True, "(from BIFAC3_DATABASE)"), (False, "(default; set BIFAC3_DATABASE to change)")])
def test_serve_banner_says_whether_the_database_is_the_default(capsys, monkeypatch, served, tmp_path,
                                                               from_environment, says):
    path = str(tmp_path / "db.sqlite3")
    settings = (Settings(database=path) if from_environment
                else Settings.model_construct(_fields_set=set(), database=path))
    monkeypatch.setattr(app.settings, "get_settings", lambda: settings)
    code, out, _ = _cli(capsys, ["serve", "--port", str(free_port())])
    assert code == 0 and len(served) == 1
    assert f"bifac3: database {path} {says}\n" in out, out


def test_supply_time_is_a_time(capsys):
    code, _, err = _cli(capsys, ["simulate", "--mass", "5", "--length", "75", "--supply", "e=75@-1"])
    assert code == 2
    assert_one_line_error(err, "--supply")
    assert "the time after @ must be >= 0 s; got -1 s" in err and "kPa" not in err, err


@pytest.mark.parametrize("at, when", [("6", "after"), ("0.2", "at")])
def test_supply_step_after_the_end_of_the_simulation(capsys, at, when):
    code, out, err = _cli(capsys, ["simulate", "--mass", "5", "--length", "75", "--supply", f"i=75@{at}",
                                   "--duration", "0.2"])
    assert code == 2 and out == ""
    assert err == (f"error: --supply: the step at {at} s comes {when} the end of the simulation "
                   "(--duration 0.2 s)\n")


def test_a_supply_step_before_the_end_is_simulated(capsys):
    out = run_json(capsys, "simulate", "--mass", "5", "--damping", "2000", "--supply", "e=75@0.19",
                   "--length", "75", "--duration", "0.2", "--samples", "21")
    assert out["p_e"][0] == 0 and out["p_e"][-1] > 0


GEOMETRY_MM = json.dumps(PROTOTYPE_MM)


def test_the_preset_note_comes_only_after_a_result(capsys):
    code, out, err = _cli(capsys, ["step", "--geometry", GEOMETRY_MM, "--mode", "tension", "--pressure", "75",
                                   "--length", "200"])
    assert code == 2 and out == ""
    assert_one_line_error(err, "--length")  # the error alone: no note before it
    code, out, err = _cli(capsys, ["step", "--geometry", GEOMETRY_MM, "--mode", "tension", "--pressure", "75",
                                   "--length", "75.3"])
    assert code == 0 and "t99 =" in out
    assert err == "note: identified and supply parameters are the 'prototype' preset's (--preset)\n"


def test_unrecognised_arguments_point_to_the_subcommand_help(capsys):
    code, _, err = _cli(capsys, ["synth", "--bogus"])
    assert code == 2
    assert err == "error: unrecognized arguments: --bogus (see bifac3 synth --help)\n"


@pytest.mark.parametrize("spec, kind", [("[1,2,3]", "an array"), (" [65.8]", "an array"), ('"r_e"', "a file"),
                                        ("65.8", "a file")])
def test_geometry_that_is_not_a_json_object(capsys, tmp_path, spec, kind):
    argv = ["characteristics", "--pressure", "75", "--geometry"]
    if kind == "a file":  # a file holding JSON that is not an object
        (tmp_path / "g.json").write_text(spec)
        spec = str(tmp_path / "g.json")
    code, _, err = _cli(capsys, [*argv, spec])
    assert code == 2
    assert_one_line_error(err, "--geometry")
    assert "must be a JSON object of lengths (r_e, r_i, r_c, L_fe, L_fc)" in err, err
    assert "No such file" not in err


@pytest.mark.parametrize("empty", ["", "  "])
def test_an_empty_geometry_is_refused(capsys, empty):
    code, out, err = _cli(capsys, ["step", "--geometry", empty, "--mode", "tension", "--pressure", "75",
                                   "--length", "75.3"])
    assert code == 2 and out == ""
    assert_one_line_error(err, "--geometry")
    assert "empty" in err


def test_seed_error_names_the_option(capsys):
    code, _, err = _cli(capsys, ["synth", "--seed", "-1"])
    assert code == 2
    assert_one_line_error(err, "--seed")
    assert ">= 0" in err and "-1" in err


@pytest.mark.parametrize("text, value", [("-1e5", -1e5), ("-2.5E+3", -2.5e3), ("-1.", -1.0), ("-.5", -0.5),
                                         ("-7", -7.0), ("-3e-2", -0.03)])
def test_negative_numbers_are_values(text, value):
    args = build_parser().parse_args(["simulate", "--mass", "5", "--length", "75", "--force", text,
                                      "--stiffness", text])
    assert args.force == value and args.stiffness == value
    assert build_parser().parse_args(["synth", "--noise-force", text]).noise_force == value


def test_a_negative_number_reaches_the_option_check(capsys):
    code, _, err = _cli(capsys, ["synth", "--noise-force", "-1e-3"])
    assert code == 2
    assert_one_line_error(err, "--noise-force")
    assert "must be >= 0" in err and "expected one argument" not in err, err


def _pyproject_version() -> str:
    with open(Path(__file__).resolve().parents[1] / "pyproject.toml", "rb") as f:
        return tomllib.load(f)["project"]["version"]


@pytest.mark.parametrize("installed", [True, False])
def test_version(capsys, monkeypatch, installed):
    if not installed:  # a source tree: the version of pyproject.toml
        def not_installed(name):
            raise importlib.metadata.PackageNotFoundError(name)

        monkeypatch.setattr(importlib.metadata, "version", not_installed)
    code, out, _ = _cli(capsys, ["--version"])
    assert code == 0
    assert out == f"bifac3 {_pyproject_version()}\n"


@pytest.fixture(scope="module")
def transient_csv(tmp_path_factory):
    from app.csv_import import dataset_csv
    from bifac3_model.identification.testbench import synthetic_transient_campaign
    from bifac3_model.supply.effects import SupplyEffect

    P = bm.PROTOTYPE
    data = synthetic_transient_campaign(P.geometry, P.identified, P.supply, modes=("compression_a",),
                                        reduced_lengths=(0.84, 0.88, 0.9, 0.92), duration=0.1, seed=7,
                                        supply_effects=(SupplyEffect("leak_c", (2e-8,)),))
    path = tmp_path_factory.mktemp("transients") / "runs.csv"
    path.write_text(dataset_csv(data))
    return path


def test_supply_loop_names_the_leak_in_engineering_units(transient_csv, tmp_path, capsys):
    """2e-8 m^3/(s Pa) is 2 dm^3/(s bar); pressures in kPa, forces in N; --identified in N/mm, mm, deg."""
    figures = tmp_path / "figures.html"
    k = bm.PROTOTYPE.identified
    identified = json.dumps({"k": k.k / 1e3, "c_m": k.c_m * 1e3, "c_e": np.degrees(k.c_e), "c_c": np.degrees(k.c_c)})
    code = main(["supply-loop", str(transient_csv), "--candidate", "leak_c", "--candidate", "valve_c",
                 "--identified", identified, "--figures", str(figures)])
    out = capsys.readouterr()
    assert code == 0, out.err
    line = next(x for x in out.out.splitlines() if x.startswith("added leak_c"))
    value, stderr = map(float, re.search(r"conductance = ([\d.]+) \+- ([\d.]+) dm\^3/\(s bar\)", line).groups())
    assert abs(value - 2.0) < 3 * stderr
    assert re.search(r"RMS pressure error [\d.]+ -> [\d.]+ kPa", out.out) and "RMS force error" in out.out
    assert "note:" not in out.err  # the identified parameters were given
    assert figures.read_text().count("plotly") > 0


def test_supply_loop_refuses_what_it_cannot_use(transient_csv, tmp_path, capsys):
    static = tmp_path / "static.csv"
    static.write_text("t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N\n" + "".join(f"{i},70,0,75,75,100\n" for i in range(12)))
    assert main(["supply-loop", str(static)]) == 2
    assert "static campaign" in capsys.readouterr().err
    assert main(["supply-loop", str(transient_csv), "--candidate", "friction"]) == 2
    assert "--candidate" in capsys.readouterr().err
    assert main(["supply-loop", str(transient_csv), "--identified", '{"k": 7}']) == 2
    err = capsys.readouterr().err
    assert "--identified" in err and "lacks c_m, c_e, c_c" in err
    assert main(["supply-loop", str(transient_csv), "--heldout-run", "0", "--heldout-run", "1", "--heldout-run", "2",
                 "--heldout-run", "3"]) == 2
    assert "heldout_runs" in capsys.readouterr().err


def test_study_cli_takes_engineering_units_and_gives_the_librarys_distributions(capsys):
    """Tolerances in mm, N/mm and degrees, points as MODE:L_MM:KPA: the same study as the library's in SI."""
    from bifac3_model.studies import tolerance_study

    args = ["study", "tolerance", "--samples", "500", "--tolerance", "r_e=0.1", "--tolerance", "c_e=0.5",
            "--tolerance", "k=0.39", "--point", "tension:75:75", "--point", "compression_b:70:50", "--seed", "3"]
    out = run_json(capsys, *args)
    lib = tolerance_study(P.geometry, P.identified, P.supply, samples=500, seed=3,
                          tolerances={"r_e": 1e-4, "c_e": np.radians(0.5), "k": 390.0},
                          points=[{"mode": "tension", "L": 0.075, "supply_pressure": 75e3},
                                  {"mode": "compression_b", "L": 0.070, "supply_pressure": 50e3}])
    for got, want in zip(out["points"], lib.points, strict=True):
        assert got["force"] == pytest.approx(want.force.as_dict(), rel=1e-12)
        assert got["t99"] == pytest.approx(want.t99.as_dict(), rel=1e-12)
    assert main([*args, "--progress"]) == 0
    captured = capsys.readouterr()
    assert "[" + "#" * 20 + "] 100 % done" in captured.err
    row = next(line for line in captured.out.splitlines() if line.startswith("tension"))
    assert f"{lib.points[0].force.p50:.1f}" in row and f"{1e3 * lib.points[0].t99.p50:.1f}" in row  # N and ms


@pytest.mark.parametrize("extra, option", [
    (["--point", "tension:200:75"], "--point"),
    (["--point", "sideways:70:75"], "--point"),
    (["--point", "tension:70:-500"], "--point"),
    (["--point", "tension:70"], "--point"),
    (["--point", "tension:70:75", "--tolerance", "k=-3"], "--tolerance"),
    (["--point", "tension:70:75", "--tolerance", "r_x=1"], "--tolerance"),
    (["--point", "tension:70:75", "--samples", "1"], "--samples"),
    (["--point", "tension:70:75", "--target", "tension=50"], "--target"),
    (["--point", "tension:70:75", "--method", "morris"], "--method"),
])
def test_study_cli_errors_name_the_option(capsys, extra, option):
    try:
        code = main(["study", "tolerance", *extra])
    except SystemExit as exit_:  # argparse's own checks
        code = exit_.code
    assert code == 2
    assert f"error: {option}:" in capsys.readouterr().err


@pytest.mark.parametrize("argv, expected", [
    # L_f of the prototype = 85.6 mm: the library's "L = 0.2 m exceeds ... L_f = 0.0856 m", in the typed units
    (["step", "--mode", "tension", "--pressure", "300", "--length", "200"],
     "error: --length: 200 mm exceeds the fibre length L_f = 85.6 mm"),
    # r_c = 4.2 mm, L_f = 123.5 mm: V_i < 0 at 102.5 mm (the central bulge crosses the axis)
    (["step", "--geometry", '{"r_e": 32.9, "r_i": 18.0, "r_c": 4.2, "L_fe": 123.5, "L_fc": 123.5}', "--mode",
      "tension", "--pressure", "300", "--length", "102.5"], "error: --geometry: has a chamber of no volume at L = 102.5 mm"),
])
def test_library_errors_speak_the_units_the_user_typed(capsys, argv, expected):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(expected), err
    assert not re.search(r"\d m\b|\d Pa\b|\d m\^3\b", err), err  # no SI value left


def test_engineering_text_converts_every_si_quantity_and_nothing_else():
    from app.units import engineering_text

    assert engineering_text("L = 0.2 m exceeds L_f = 0.0856 m; v = 2 m/s, 5 modes, 3 mm") == \
        "L = 200 mm exceeds L_f = 85.6 mm; v = 2 m/s, 5 modes, 3 mm"
    assert engineering_text("V = -2.78e-05, 0.000266, 0.000483 m^3 between 0.02 and 0.0856 m") == \
        "V = -27.8, 266, 483 cm^3 between 20 and 85.6 mm"
    assert engineering_text("p = 75000 Pa, got -200 kPa; C = 2.4e-09 m^3/(s Pa); k = 7800 N/m") == \
        "p = 75 kPa, got -200 kPa; C = 0.24 dm^3/(s bar); k = 7.8 N/mm"
