"""The printable design report in Chromium: served under the app's Content-Security-Policy, and as
the self-contained file of `bifac3 report`; both plots drawn, printed to an A4 PDF whose text has the
requirements' criteria, the failed verdict and the warning codes."""

import math

import httpx
import pytest
from pypdf import PdfReader

from app.cli import main
from app.store import Store

from .conftest import ARTIFACTS, screenshot

pytestmark = pytest.mark.slow  # Chromium against a real server

GEOMETRY = {"r_e": 0.0658, "r_i": 0.0601, "r_c": 0.0501, "L_fe": 0.0856, "L_fc": 0.0856}
P = 150e3
CONTENT = {
    # the prototype cannot pull 5000 N, and a 30 mm stroke below 0.95 L_f = 81.3 mm goes down to
    # 51.3 mm, under 2/pi L_f = 54.5 mm where the external membrane passes a half circle
    "rapid": {"tensile_force": 5000.0, "stroke": 0.030, "compressive_force": 200.0, "supply_pressure": P,
              "response_time": 0.1},
    "detailed": {"geometry": GEOMETRY, "pressures": [P]},
    "identified": {"preset": "prototype"},
    "notes": "Gripper for the <b>press line</b> & the 2nd station.",
}
NAME = "Gripper <v2> & co"
CRITERIA = ("tensile force over the stroke", "push over the stroke", "model valid over the stroke",
            "response time t99")
PUSH_A = math.pi * GEOMETRY["r_i"] ** 2 * P
"""Compression A pushes with pi r_i^2 p at every length (ideal model, eq. 16) [N]."""


def _pdf_text(path) -> str:
    return "\n".join(p.extract_text() for p in PdfReader(str(path)).pages)


def _plots_drawn(page) -> None:
    page.wait_for_selector("body[data-ready='1']", timeout=30_000)
    curves = page.evaluate("document.getElementById('plot-report-curves').data.map((t) => ({name: t.name, y: t.y}))")
    steps = page.evaluate("document.getElementById('plot-report-steps').data.length")
    assert len(curves) == 3 and steps == 3
    push = next(c for c in curves if c["name"].startswith("compression A"))
    assert "150 kPa" in push["name"]
    assert all(abs(-F - PUSH_A) < 1e-6 * PUSH_A for F in push["y"])


def _check_pdf(text: str) -> None:
    for criterion in CRITERIA:
        assert criterion in text, criterion
    assert "FAIL" in text and "phi_past_half_circle" in text
    assert NAME in text and "<b>press line</b>" in text  # typed text printed as text


def test_served_report_draws_both_plots_and_prints_to_a4(page, server):
    d = httpx.post(f"{server}/api/v1/designs", json={"name": NAME, "content": CONTENT}).raise_for_status().json()
    response = page.goto(f"{server}/api/v1/designs/{d['id']}/report")
    assert response.ok and "default-src 'self'" in response.headers["content-security-policy"]
    _plots_drawn(page)
    assert page.locator("h1").inner_text() == NAME
    assert page.locator("#print-report").is_visible()
    screenshot(page, "13-report")
    pdf = ARTIFACTS.parent / "13-report.pdf"
    page.pdf(path=str(pdf), format="A4", print_background=True)
    text = _pdf_text(pdf)
    _check_pdf(text)
    assert "Print or save as PDF" not in text  # no buttons on paper
    assert len(PdfReader(str(pdf)).pages) >= 2
    assert page.console_errors == []


def test_the_report_stays_a_white_sheet_under_a_dark_system_theme(page, server):
    # the dashboard's plots follow a dark theme; printed, the report's must not be dark boxes
    d = httpx.post(f"{server}/api/v1/designs", json={"name": "dark", "content": CONTENT}).raise_for_status().json()
    page.emulate_media(color_scheme="dark")
    page.goto(f"{server}/api/v1/designs/{d['id']}/report")
    _plots_drawn(page)
    page.emulate_media(media="print", color_scheme="dark")
    colours = page.evaluate("""() => [...document.querySelectorAll('.plot')].map((el) => [
        getComputedStyle(el.querySelector('.svg-container > .main-svg')).backgroundColor,
        getComputedStyle(el.querySelector('rect.bg')).fill,
        getComputedStyle(el.querySelector('.xtick text')).fill])""")
    assert colours == [["rgb(255, 255, 255)", "rgb(255, 255, 255)", "rgb(27, 27, 27)"]] * 2
    assert page.evaluate("getComputedStyle(document.querySelector('.toolbar')).display") == "none"


def test_the_report_file_opens_with_no_server(page, tmp_path):
    db = str(tmp_path / "report.sqlite3")
    store = Store(db)
    d = store.create_design(NAME, CONTENT)
    store.close()
    out = tmp_path / "gripper.html"
    assert main(["report", d["id"], "--database", db, "--out", str(out)]) == 0
    requests = []
    page.on("request", lambda r: requests.append(r.url))
    page.goto(out.as_uri())
    _plots_drawn(page)
    assert all(url.startswith("file://") for url in requests), requests  # plotly.js and the plot code inlined
    pdf = ARTIFACTS.parent / "13-report-file.pdf"
    page.pdf(path=str(pdf), format="A4")
    _check_pdf(_pdf_text(pdf))
    assert page.console_errors == []
