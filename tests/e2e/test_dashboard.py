"""A user's journey through every stage, in a real browser, checking the plots' data."""

import re

import pytest

import bifac3_model as bm
from bifac3_model.model.effects import Effect

from ..helpers import dataset_csv
from .conftest import screenshot

pytestmark = pytest.mark.slow  # Chromium against a real server


def wait_ready(page):
    page.wait_for_selector("body[data-ready='1']", timeout=60_000)


def traces(page, plot_id):
    return page.evaluate(f"() => (document.getElementById('{plot_id}').data || []).map(t => ({{name: t.name, "
                         f"type: t.type, n: (t.x || []).length, x: t.x, y: t.y}}))")


def wait_render(page, key, since):
    page.wait_for_function(f"() => (window.bifac3.timing.lastRender.{key} || 0) > {since}", timeout=30_000)


def campaign_csv(effects=(), seed=1) -> str:
    P = bm.PROTOTYPE
    d, _ = bm.synthetic_campaign(P.geometry, P.identified, effects, seed=seed)
    return dataset_csv(d)


def test_journey_through_every_stage(page, server, tmp_path):
    page.goto(server + "/")
    wait_ready(page)

    # Stage 1: the recommendation appears and both plots carry their data.
    assert "grid points meet every requirement" in page.inner_text("#rapid-message")
    assert "connection radius r" in page.inner_text("#rapid-margins")
    region = traces(page, "plot-rapid-region")
    assert region[0]["type"] == "heatmap" and any(t["name"] == "recommended" for t in region)
    curves = traces(page, "plot-rapid-curves")
    names = [t["name"] for t in curves]
    assert any(n.startswith("tension, δ = 2.75") for n in names) and "compression A (all δ)" in names
    tension = next(t for t in curves if t["name"].startswith("tension, δ = 2.75"))
    # eq. (13) crosses zero at L/L_f = 2/pi
    cross = [x for x, y0, y1 in zip(tension["x"], tension["y"], tension["y"][1:], strict=False) if y0 < 0 <= y1]
    assert cross and abs(cross[0] - 0.6366) < 0.01
    screenshot(page, "1-rapid")

    # Clicking another point of the feasible region makes it the design.
    page.locator("#plot-rapid-region").scroll_into_view_if_needed()
    box = page.locator("#plot-rapid-region .nsewdrag").bounding_box()
    t0 = page.evaluate("performance.now()")
    page.mouse.click(box["x"] + 0.75 * box["width"], box["y"] + 0.75 * box["height"])
    wait_render(page, "rapid", t0)
    chosen = page.evaluate("window.bifac3.state.chosen")
    assert chosen and chosen["r"] > 0 and any(t["name"] == "chosen" for t in traces(page, "plot-rapid-region"))
    assert f"{chosen['r'] * 1e3:.4g}"[:4] in page.inner_text("#rapid-margins")

    # ... and so does typing it (keyboard only)
    page.fill("#choose-r", "30")
    page.fill("#choose-L_f", "120")
    t0 = page.evaluate("performance.now()")
    page.focus("#choose-point")
    page.keyboard.press("Enter")
    wait_render(page, "rapid", t0)
    assert page.evaluate("window.bifac3.state.chosen") == {"r": 0.03, "L_f": 0.12}
    assert "30 mm" in page.inner_text("#rapid-margins")

    # Changing an input updates the plots without a reload.
    t0 = page.evaluate("performance.now()")
    page.fill("#rapid-tensile_force", "800")
    wait_render(page, "rapid", t0)
    assert "800 N" in page.inner_text("#rapid-margins")

    # Stage 2: detailed design, three modes at two pressures, warnings next to the curves.
    page.click("#tab-detailed")
    detailed = traces(page, "plot-detailed-curves")
    assert len(detailed) == 6 and all(t["n"] == 100 for t in detailed)
    comp_a = next(t for t in detailed if t["name"].startswith("compression A, 75"))
    assert abs(comp_a["y"][0] - (-3.14159 * 0.0601**2 * 75e3)) < 1.0  # F = -pi r_i^2 p
    assert "phi_past_half_circle" in page.inner_text("#detailed-warnings")
    assert "22.95 mm" in page.inner_text("#detailed-table")
    # headline forces from the working range (the tensile stroke, 62.65-81.32 mm), with where: at
    # 150 kPa compression A's pi r_i^2 p = 1702 N, not 2487 N from phi > pi/2
    table = page.inner_text("#detailed-table")
    assert "L = 62.65–81.32 mm" in table and "1702 N (compression A, 150 kPa" in table, table
    assert "25710" not in table
    y_range = page.evaluate("document.getElementById('plot-detailed-curves').layout.yaxis.range")
    assert -2400 < y_range[0] < -1702 and 6356 < y_range[1] < 7200, y_range  # the working range's forces, padded
    assert len(traces(page, "plot-detailed-bifac2")) == 3
    screenshot(page, "2-detailed")

    # A server error appears next to the field, in words.
    t0 = page.evaluate("performance.now()")
    page.fill("#detailed-r_c", "70")
    page.wait_for_function("() => document.getElementById('err-detailed-r_c').textContent.length > 0")
    assert "must be smaller than `r_i`" in page.inner_text("#err-detailed-r_c")
    page.fill("#detailed-r_c", "50.1")
    wait_render(page, "detailed", t0)

    # Stage 3: identified characteristics, step responses with t99 (Table 1), load simulation.
    page.click("#tab-identified")
    page.wait_for_function("() => document.getElementById('plot-identified-step').data")
    steps = traces(page, "plot-identified-step")
    assert len(steps) == 3
    t99 = {re.sub(":.*", "", t["name"]): float(re.search(r"t99 = ([\d.]+)", t["name"]).group(1)) for t in steps}
    assert abs(t99["tension"] - 56) < 2.8 and abs(t99["compression A"] - 42) < 2.1 and abs(t99["compression B"] - 57) < 2.9
    assert len(traces(page, "plot-identified-curves")) == 9
    page.wait_for_function("() => (document.getElementById('plot-identified-load').data || []).length == 2")
    # the compression steps pass through a reversed central membrane: said, with when (in ms); the
    # default load simulation is valid throughout
    page.wait_for_function("() => document.getElementById('identified-step-warnings').textContent.length > 0")
    text = page.inner_text("#identified-step-warnings")
    assert re.search(r"compression A: pressure_reversal \(t = [\d.]+–[\d.]+ ms\)", text), text
    assert "tension:" not in text and "np.float64" not in text
    assert page.inner_text("#load-warnings").strip() == ""
    screenshot(page, "3-identified")

    # Measured data: a bad CSV is explained in words; a good one runs the loop and shows the report.
    page.click("#tab-data")
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_kg\n1,70,0,75,75,100\n")
    page.set_input_files("#csv-file", str(bad))
    page.wait_for_function("() => document.getElementById('data-error').textContent.length > 0")
    assert "unknown unit 'kg'" in page.inner_text("#data-error")
    good = tmp_path / "bench.csv"
    good.write_text(campaign_csv([Effect("friction", (15.0,))]))
    page.set_input_files("#csv-file", str(good))
    page.wait_for_selector("#loop-effects li", timeout=60_000)
    assert page.inner_text("#loop-effects").startswith("friction")
    assert "held-out" in page.inner_text("#loop-metrics")
    assert len(traces(page, "plot-loop-measured")) == 3 and traces(page, "plot-loop-residuals")
    with page.expect_download() as dl:  # the readable HTML report, from the dashboard
        page.click("#loop-html")
    html_report = open(dl.value.path()).read()
    assert html_report.startswith("<!doctype html") and "friction" in html_report
    screenshot(page, "4-measured-data")
    page.click("#use-model")
    page.wait_for_function("() => document.getElementById('identified-effects').textContent.includes('friction')")

    # Designs: save one, it survives a reload, and opening it restores the inputs.
    page.click("#tab-designs")
    page.fill("#design-name", "gripper")
    page.click("#design-save")
    page.wait_for_selector("#design-list td:text('gripper')")
    page.reload()
    wait_ready(page)
    page.click("#tab-designs")
    page.wait_for_selector("#design-list td:text('gripper')")
    screenshot(page, "5-designs")
    # the only console errors are the browser's notes of the 422 answers to the two bad inputs above
    provoked = [e for e in page.console_errors if "status of 422" in e]
    assert [e for e in page.console_errors if e not in provoked] == [] and 1 <= len(provoked) <= 3


def test_copied_link_restores_the_state(page, server, browser):
    page.goto(server + "/")
    wait_ready(page)
    page.select_option("#pressure-unit", "bar")
    page.fill("#rapid-stroke", "22")
    page.click("#tab-detailed")
    page.fill("#detailed-pressures", "1.5, 3")
    page.wait_for_timeout(300)
    url = page.url
    other = browser.new_page()
    other.goto(url)
    other.wait_for_selector("body[data-ready='1']", timeout=60_000)
    assert other.input_value("#rapid-stroke") == "22"
    assert other.input_value("#pressure-unit") == "bar"
    assert other.get_attribute("#tab-detailed", "aria-selected") == "true"
    names = [t["name"] for t in traces(other, "plot-detailed-curves")]
    assert "tension, 1.5 bar" in names and "tension, 3 bar" in names
    other.close()


def test_keyboard_labels_and_no_external_requests(page, server):
    external = []
    page.on("request", lambda r: external.append(r.url) if not r.url.startswith(server) else None)
    page.goto(server + "/")
    wait_ready(page)
    unlabeled = page.evaluate("""() => [...document.querySelectorAll('input, select')]
        .filter(el => !(el.labels && el.labels.length) && !el.getAttribute('aria-label')).map(el => el.id)""")
    assert unlabeled == []
    page.focus("#tab-rapid")
    page.keyboard.press("ArrowRight")
    assert page.evaluate("document.activeElement.id") == "tab-detailed"
    assert page.get_attribute("#panel-detailed", "hidden") is None
    assert external == []
    r = page.request.get(server + "/vendor/plotly.min.js")
    assert r.ok and "max-age" in r.headers["cache-control"]
    assert "default-src 'self'" in page.request.get(server + "/").headers["content-security-policy"]
    assert page.console_errors == []


def test_plot_exports(page, server):
    page.goto(server + "/")
    wait_ready(page)
    with page.expect_download() as dl:
        page.click("[data-plot='plot-rapid-curves'] button:text('Export CSV')")
    text = open(dl.value.path()).read()
    assert text.startswith("trace,x,y") and "tension, δ = 2.75" in text
    with page.expect_download() as dl:
        page.click("[data-plot='plot-rapid-curves'] button:text('Export SVG')")
    assert dl.value.suggested_filename.endswith(".svg")
    assert page.console_errors == []


def test_supply_loop_on_recorded_transients(page, server, tmp_path):
    """Recorded transients with a leaking central chamber: uploading them runs the supply loop as a
    job (progress shown), which names the leak; the per-run overlays show measured and model
    pressures in kPa; the fitted supply side then drives the identified evaluation."""
    from app.csv_import import dataset_csv as transient_csv
    from bifac3_model.identification.testbench import synthetic_transient_campaign
    from bifac3_model.supply.effects import SupplyEffect

    P = bm.PROTOTYPE
    data = synthetic_transient_campaign(P.geometry, P.identified, P.supply, modes=("compression_a",),
                                        reduced_lengths=(0.84, 0.88, 0.9, 0.92), duration=0.1, seed=7,
                                        supply_effects=(SupplyEffect("leak_c", (2e-8,)),))
    path = tmp_path / "transients.csv"
    path.write_text(transient_csv(data))
    page.goto(server)
    wait_ready(page)
    page.click("#tab-data")
    page.set_input_files("#csv-file", str(path))
    page.wait_for_selector("#supply-job:not([hidden])", timeout=30_000)
    page.wait_for_function("() => document.querySelector('#supply-report .conclusion')", timeout=600_000)
    report = page.inner_text("#supply-report")
    assert "Added leak_c" in report and "leak_c: conductance" in report
    assert "held-out runs" in page.inner_text("#supply-metrics")
    shown = page.evaluate("() => document.getElementById('plot-supply-transients').data.map(t => [t.name, t.visible])")
    assert len(shown) == 9 * 4 and all(v for _, v in shown[:9]) and not any(v for _, v in shown[9:])
    y = page.evaluate("() => document.getElementById('plot-supply-transients').data[0].y")
    assert 60 < max(y) < 90  # kPa on screen: the 75 kPa step, a leak below it
    screenshot(page, "6-supply-loop")
    page.click("#use-supply")
    try:
        page.wait_for_function("() => document.getElementById('identified-effects').textContent.includes('leak_c')")
    except Exception:
        raise AssertionError(page.inner_text("#identified-effects")) from None
    assert page.evaluate("() => window.bifac3.state.supplyModel.supply_effects[0].name") == "leak_c"
    assert page.console_errors == []


def test_stage_3_edits_the_supply_and_follows_the_geometry(page, server):
    """The sized design (r_e = 10.3 mm, L_f = 51.55 mm): the load simulation's initial length
    follows the geometry (0.88 L_f = 45.4 mm, to 0.1 mm, where the default 75 mm was refused), Simulate
    runs; the supply parameters are shown as the prototype's, in engineering units, and editing a
    port's conductance changes the step response."""
    page.goto(server + "/")
    wait_ready(page)
    page.click("#tab-detailed")
    for name, value in (("r_e", "10.3"), ("r_i", "9.3"), ("r_c", "7.8"), ("L_fe", "51.55"), ("L_fc", "51.55")):
        page.fill(f"#detailed-{name}", value)
    page.dispatch_event("#detailed-form", "input")
    page.wait_for_function("() => document.getElementById('load-L0').value === '45.4'")
    page.click("#tab-identified")
    legend = page.inner_text("#identified-form legend")
    assert "prototype" in legend and page.input_value("#identified-conductance_i") == "3.83"
    assert page.input_value("#identified-dead_volume_c") == "8.09"
    since = page.evaluate("window.bifac3.timing.lastRender.identified || 0")
    page.dispatch_event("#identified-form", "input")  # stage 3 on the new geometry
    wait_render(page, "identified", since)
    before = {t["name"].split(":")[0]: t["name"] for t in traces(page, "plot-identified-step")}
    page.click("#load-run")
    page.wait_for_function("() => (document.getElementById('plot-identified-load').data || []).length == 2")
    assert "must lie" not in page.inner_text("#load-warnings")
    page.fill("#identified-conductance_i", "1.0")  # a smaller intermediate port: every mode fills it
    page.dispatch_event("#identified-form", "input")
    # the step plot redrawn with the new port (a render of the old inputs may still land first)
    page.wait_for_function("(old) => (document.getElementById('plot-identified-step').data || [])"
                           ".map(t => t.name).sort().join('|') !== old", arg="|".join(sorted(before.values())),
                           timeout=30_000)
    after = {t["name"].split(":")[0]: t["name"] for t in traces(page, "plot-identified-step")}

    def t99(name):
        return float(re.search(r"t99 = ([\d.]+)", name).group(1))

    for mode in ("tension", "compression A"):  # both fill the intermediate chamber through that port
        assert t99(after[mode]) > 1.2 * t99(before[mode]), (before, after)
    screenshot(page, "3-identified-supply")
    # a length past the fibres: refused under the field, in the units on screen (mm), not SI
    page.fill("#load-L0", "60")
    page.dispatch_event("#load-L0", "input")
    page.click("#load-run")
    page.wait_for_function("() => document.getElementById('err-load-L0').textContent.length > 0")
    message = page.inner_text("#err-load-L0")
    assert "60 mm" in message and "51.55 mm" in message and " m " not in message, message


def test_requirements_travel_through_the_stages_with_their_check(page, server):
    """300 N pull over 12 mm, 200 N push, 600 kPa, 90 mm envelope: the recommendation passes the
    check at stage 1; "Use this point" carries its starting geometry and the requirement's
    pressure to stage 2, whose check table (ideal model) passes against /detailed/check asked
    directly; stage 3 shows the identified model's table; a response time of 1 ms fails there,
    named; a pull of 5000 N makes stage 2 fail on the tensile force, named in the verdict."""
    page.goto(server + "/")
    wait_ready(page)
    since = page.evaluate("window.bifac3.timing.lastRender.rapid || 0")
    for name, value in (("tensile_force", "300"), ("stroke", "12"), ("compressive_force", "200"),
                        ("supply_pressure", "600"), ("max_outer_diameter", "90")):
        page.fill(f"#rapid-{name}", value)
    page.dispatch_event("#rapid-form", "input")
    wait_render(page, "rapid", since)
    page.wait_for_function("() => document.getElementById('rapid-check-box').dataset.pass === 'true'")
    assert "Passes every requirement" in page.inner_text("#rapid-check-verdict")
    screenshot(page, "12-rapid-check")
    since = page.evaluate("window.bifac3.timing.lastRender.detailed || 0")
    page.click("#rapid-to-detailed")
    wait_render(page, "detailed", since)
    geometry = {n: float(page.input_value(f"#detailed-{n}")) / 1e3 for n in ("r_e", "r_i", "r_c", "L_fe", "L_fc")}
    assert page.input_value("#detailed-pressures") == "600"
    page.wait_for_function("() => document.getElementById('detailed-check-box').dataset.pass === 'true'")
    requirements = {"tensile_force": 300, "stroke": 0.012, "compressive_force": 200, "supply_pressure": 600e3,
                    "max_outer_diameter": 0.09}
    direct = page.evaluate("async (b) => (await fetch('api/v1/detailed/check', {method: 'POST', headers: "
                           "{'Content-Type': 'application/json'}, body: JSON.stringify(b)})).json()",
                           {"geometry": geometry, "requirements": requirements})
    assert direct["pass"] is True  # the geometry as shown on screen (6 digits in mm) passes too
    rows = page.eval_on_selector_all("#detailed-check tbody tr", "rs => rs.map(r => [r.dataset.criterion, "
                                     "r.cells[5].textContent])")
    assert [n for n, _ in rows] == [c["name"] for c in direct["criteria"]] and all(v == "pass" for _, v in rows)
    screenshot(page, "12-detailed-check")
    # stage 3: the identified model's table, and a response time it cannot meet
    page.click("#tab-rapid")
    page.fill("#rapid-response_time", "1")
    page.dispatch_event("#rapid-form", "input")
    page.click("#tab-identified")
    page.wait_for_function("() => document.querySelector(\"#identified-check tr[data-criterion='response_time']\")"
                           " && document.getElementById('identified-check-box').dataset.pass === 'false'",
                           timeout=30_000)
    assert "longest t99" in page.inner_text("#identified-check-verdict")
    screenshot(page, "12-identified-check")
    # a requirement changed to fail at stage 2 names its failing criterion
    page.click("#tab-rapid")
    page.fill("#rapid-response_time", "")
    page.fill("#rapid-tensile_force", "5000")
    page.dispatch_event("#rapid-form", "input")
    page.click("#tab-detailed")
    page.wait_for_function("() => document.getElementById('detailed-check-box').dataset.pass === 'false'",
                           timeout=30_000)
    verdict = page.inner_text("#detailed-check-verdict")
    assert verdict.startswith("Fails: smallest tensile force over the stroke") and "5000 N" in verdict, verdict
    assert page.inner_text("#detailed-check tr[data-criterion='tensile_force'] td:last-child") == "FAIL"
