"""The work around the stages, in a real browser: compare designs, help on every input, stale
results marked, any screen (360 px, dark theme), a user's text shown as text in every legend."""

import json
import time
import urllib.request

import pytest

import bifac3_model as bm

from .conftest import screenshot
from .test_dashboard import traces, wait_ready, wait_render

pytestmark = pytest.mark.slow  # Chromium against a real server

EVIL = '<a href="https://evil.example/x">evil</a>'


def _api(server, path, body=None, method=None):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(server + path, data=data, method=method or ("POST" if body is not None else "GET"),
                                 headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(req) as r:
        return json.loads(r.read() or b"null")


def _save(server, name, scale, requirements):
    g = bm.PROTOTYPE.geometry
    geometry = {k: v * scale for k, v in g.as_dict().items()}
    content = {"rapid": requirements, "detailed": {"geometry": geometry, "pressures": [requirements["supply_pressure"]]}}
    return _api(server, "/api/v1/designs", {"name": name, "content": content})["id"]


REQ = {"tensile_force": 300.0, "stroke": 0.012, "compressive_force": 200.0, "supply_pressure": 150e3}


def _designs_tab(page, server):
    page.goto(server + "/")
    wait_ready(page)
    page.click("#tab-designs")


def test_compare_three_saved_designs(page, server):
    """Three saved designs (the prototype at 0.8, 1 and 1.2 times its size) side by side: each cell
    of the table is the value of the design's summary (GET /designs/{id}/summary, read here
    directly), the best of a row is marked (the smallest is the 0.8 design's outer diameter, the
    largest pull the 1.2 design's), and the nine curves are listed under a plot that keeps its size."""
    ids = [_save(server, f"compare {s}", s, REQ) for s in (0.8, 1.0, 1.2)]
    _designs_tab(page, server)
    since = page.evaluate("window.bifac3.timing.lastRender.compare || 0")
    for i in ids:
        page.check(f".compare-pick[data-id='{i}']")
    wait_render(page, "compare", since)
    summaries = [_api(server, f"/api/v1/designs/{i}/summary") for i in ids]
    heads = page.eval_on_selector_all("#compare-table thead th", "ths => ths.map(t => t.textContent)")
    assert heads[1:] == ["compare 0.8", "compare 1.0", "compare 1.2"]

    def row(label):
        return page.eval_on_selector_all(f"#compare-table tr[data-row='{label}'] td",
                                         "tds => tds.map(t => [t.textContent, t.classList.contains('best')])")

    diameters = row("outer diameter")
    for (text, _), s in zip(diameters, summaries, strict=True):
        assert abs(float(text) - s["envelope"]["outer_diameter"] * 1e3) <= 5e-4 * s["envelope"]["outer_diameter"] * 1e3
    assert [best for _, best in diameters] == [True, False, False]
    pulls = row("smallest pull over the stroke")
    for (text, _), s in zip(pulls, summaries, strict=True):
        assert abs(float(text) - s["forces"]["min_tensile"]) <= 5e-4 * abs(s["forces"]["min_tensile"])
    assert [best for _, best in pulls] == [False, False, True]
    t99 = row("t99 tension")
    for (text, _), s in zip(t99, summaries, strict=True):
        assert abs(float(text) - s["steps"]["t99"]["tension"] * 1e3) <= 5e-4 * s["steps"]["t99"]["tension"] * 1e3
    verdicts = [t for t, _ in row("requirements, ideal model")]
    assert verdicts == [("pass" if s["check"]["pass"] else t) for t, s in zip(verdicts, summaries, strict=True)]
    assert len(traces(page, "plot-compare")) == 9
    items = page.eval_on_selector_all("#plot-compare-legend li", "lis => lis.map(l => l.textContent)")
    assert len(items) == 9 and all("(compare " in t for t in items)
    height = page.evaluate("document.getElementById('plot-compare')._fullLayout._size.h")
    assert height > 250, height  # the plot area is not squeezed by a legend
    page.locator("#compare").scroll_into_view_if_needed()
    screenshot(page, "13-compare")


def test_help_on_every_input_and_a_glossary(page, server):
    """Every input and select of the page has a help text, linked by aria-describedby (read with the
    field by a screen reader) and shown when the field has keyboard focus; the glossary explains the
    three modes."""
    page.goto(server + "/")
    wait_ready(page)
    fields = page.eval_on_selector_all("input[id], select[id]", "els => els.map(e => e.id)")
    helped = page.eval_on_selector_all(
        "input[id], select[id]",
        "els => els.filter(e => (e.getAttribute('aria-describedby') || '').split(' ').some(id => "
        "id.startsWith('help-') && document.getElementById(id) && document.getElementById(id).textContent.length > 20))"
        ".map(e => e.id)")
    assert len(fields) >= 45 and helped == fields, set(fields) - set(helped)
    page.focus("#rapid-safety_factor")
    assert page.is_visible("#help-rapid-safety_factor")
    assert not page.is_visible("#help-rapid-stroke")
    page.click("#glossary summary")
    glossary = page.inner_text("#glossary")
    for term in ("Tension mode", "Compression A", "Compression B", "t99", "Working range"):
        assert term in glossary.replace("\n", " ")
    page.click("#show-help")
    assert page.is_visible("#help-detailed-r_c") or page.evaluate(
        "getComputedStyle(document.getElementById('help-identified-k')).display") == "block"
    screenshot(page, "13-help")


def test_results_are_marked_stale_until_recomputed(page, server):
    """An infeasible request (a 10 mm envelope) greys figure 10 with the reason on it, and a feasible
    one clears it; an invalid geometry (r_c larger than r_i) greys the detailed plots until fixed."""
    page.goto(server + "/")
    wait_ready(page)
    since = page.evaluate("window.bifac3.timing.lastRender.rapid || 0")
    page.fill("#rapid-max_outer_diameter", "10")
    page.dispatch_event("#rapid-form", "input")
    wait_render(page, "rapid", since)
    fig = page.locator("#plot-rapid-curves").locator("xpath=ancestor::figure")
    assert fig.evaluate("f => f.classList.contains('stale')")
    assert "nothing meets the requirements" in fig.locator(".stale-reason").inner_text()
    screenshot(page, "13-stale")
    since = page.evaluate("window.bifac3.timing.lastRender.rapid || 0")
    page.fill("#rapid-max_outer_diameter", "")
    page.dispatch_event("#rapid-form", "input")
    wait_render(page, "rapid", since)
    assert not fig.evaluate("f => f.classList.contains('stale')")
    page.click("#tab-detailed")
    page.fill("#detailed-r_c", "70")
    page.dispatch_event("#detailed-form", "input")
    page.wait_for_function("() => document.getElementById('plot-detailed-curves').closest('figure')"
                           ".classList.contains('stale')")
    reason = page.inner_text("#plot-detailed-curves >> xpath=ancestor::figure >> .stale-reason")
    assert "r_c" in reason and "70 mm" in reason, reason
    since = page.evaluate("window.bifac3.timing.lastRender.detailed || 0")
    page.fill("#detailed-r_c", "50.1")
    page.dispatch_event("#detailed-form", "input")
    wait_render(page, "detailed", since)
    assert not page.evaluate("document.getElementById('plot-detailed-curves').closest('figure')"
                             ".classList.contains('stale')")


def test_no_horizontal_scroll_at_360_px(browser, server):
    """At 360 px wide every tab fits the viewport: no horizontal scrolling."""
    context = browser.new_context(viewport={"width": 360, "height": 800})
    page = context.new_page()
    try:
        page.goto(server + "/")
        wait_ready(page)
        for tab in ("rapid", "detailed", "identified", "data", "designs"):
            page.click(f"#tab-{tab}")
            page.wait_for_timeout(300)
            width = page.evaluate("document.documentElement.scrollWidth")
            assert width <= 360, (tab, width)
        page.click("#tab-rapid")
        screenshot(page, "13-narrow-360")
    finally:
        context.close()


def test_dark_theme_follows_the_system(browser, server):
    """With the system in dark mode the page and its plots are dark (the plot's paper colour is the
    panel's), and every series of figure 10 differs from the others by line style or marker, not
    colour alone."""
    context = browser.new_context(viewport={"width": 1400, "height": 1000}, color_scheme="dark")
    page = context.new_page()
    try:
        page.goto(server + "/")
        wait_ready(page)
        bg = page.evaluate("getComputedStyle(document.body).backgroundColor")
        assert bg == "rgb(22, 23, 26)", bg
        paper = page.evaluate("document.getElementById('plot-rapid-curves')._fullLayout.paper_bgcolor")
        assert paper == "#1f2126", paper
        styles = page.evaluate("document.getElementById('plot-rapid-curves').data.map(t => "
                               "[(t.line || {}).dash || 'solid', (t.marker || {}).symbol || 'none'].join('/'))")
        assert len(styles) == len(set(styles)), styles
        screenshot(page, "13-dark")
    finally:
        context.close()


def test_a_name_with_markup_is_text_in_every_legend_and_table(page, server):
    """A design named with an HTML link: in the overlay's series list, the compare table, and
    Plotly's own legend (two designs, six series) the markup shows as text, and no link to the
    other host exists anywhere on the page."""
    evil = _save(server, EVIL, 1.0, REQ)
    plain = _save(server, "plain", 0.9, REQ)
    _designs_tab(page, server)
    since = page.evaluate("window.bifac3.timing.lastRender.compare || 0")
    page.check(f".compare-pick[data-id='{evil}']")
    page.check(f".compare-pick[data-id='{plain}']")
    wait_render(page, "compare", since)
    assert EVIL in page.inner_text("#compare-table thead")
    legend = page.eval_on_selector_all("#plot-compare .legend text", "ts => ts.map(t => t.textContent)")
    assert len(legend) == 6 and any(EVIL in t for t in legend), legend
    since = page.evaluate("window.bifac3.timing.lastRender.detailed || 0")
    page.click("#design-list tr:has-text('evil') input[aria-label^='Overlay']")
    page.click("#tab-detailed")
    wait_render(page, "detailed", since)
    items = page.eval_on_selector_all("#plot-detailed-curves-legend li", "lis => lis.map(l => l.textContent)")
    assert any(EVIL in t for t in items), items
    assert page.locator("a[href*='evil.example']").count() == 0
    assert page.evaluate("document.querySelectorAll('svg a').length") == 0


def test_the_dashboard_asks_for_the_token_once_and_keeps_it(browser, tmp_path):
    """A server with BIFAC3_AUTH=token: the dashboard asks for the token once (the first 401),
    keeps it for the session (every later request carries it: the page gets ready, a design is
    saved and listed), and never puts it in the URL."""
    import os
    import subprocess
    import sys

    from tests.support.servers import start_app

    db = str(tmp_path / "t.sqlite3")
    made = subprocess.run([sys.executable, "-m", "app.cli", "users", "add", "ann", "--database", db],
                          capture_output=True, text=True, timeout=60)
    token = made.stdout.strip().splitlines()[-1]
    proc, url = start_app(["uvicorn", "app.main:app"], db, env=dict(os.environ, BIFAC3_AUTH="token"))
    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    page = context.new_page()
    asked = []

    def answer(dialog):
        asked.append(dialog.message)
        dialog.accept(token)

    page.on("dialog", answer)
    try:
        page.goto(url + "/")
        wait_ready(page)
        assert len(asked) == 1 and "API token" in asked[0], asked
        page.click("#tab-designs")
        page.fill("#design-name", "ann's design")
        page.click("#design-save")
        page.wait_for_selector("#design-list tr:has-text(\"ann's design\")")
        assert len(asked) == 1 and token not in page.url
        listed = _api_with(url, "/api/v1/designs", token)
        assert [d["name"] for d in listed] == ["ann's design"]
    finally:
        context.close()
        proc.terminate()
        proc.wait(10)


def _study(server, body, seconds=60):
    """POST the study ``body`` to the API and poll it every 0.1 s, for at most ``seconds``: its last state."""
    job = _api(server, "/api/v1/studies", body)
    for _ in range(int(seconds * 10)):
        job = _api(server, f"/api/v1/studies/{job['id']}")
        if job["status"] == "done":
            break
        time.sleep(0.1)
    return job


def _api_with(server, path, token):
    req = urllib.request.Request(server + path, headers={"Authorization": f"Bearer {token}"})
    with urllib.request.urlopen(req) as r:
        return json.loads(r.read())


def test_a_tolerance_study_runs_with_a_progress_bar_and_plots_its_distributions(page, server):
    """The Studies tab draws 4000 actuators of the current design (radii 0.1 mm, angles 0.5 deg, k 5 %): a
    progress bar while it runs; then the table and the plot show the API's percentiles, forces in N and
    t99 in ms."""
    page.goto(server + "/")
    wait_ready(page)
    page.click("#tab-studies")
    page.fill("#study-samples", "4000")
    page.click("#run-study")
    page.wait_for_selector("#study-job:not([hidden])", timeout=30_000)
    page.wait_for_function("() => document.querySelectorAll('#study-table tbody tr').length === 3", timeout=120_000)
    body = page.evaluate("() => window.bifac3.lastStudyBody")
    result = _study(server, body)
    rows = page.eval_on_selector_all("#study-table tbody tr", "rs => rs.map(r => [...r.cells].map(c => c.textContent))")
    for row, p in zip(rows, result["result"]["points"], strict=True):
        assert row[1] == "4000"
        assert row[3] == f"{p['force']['p50']:.1f}" and row[8] == f"{1e3 * p['t99']['p50']:.2f}"
        assert row[11] == f"{1e3 * p['stroke']['p50']:.2f}"
        assert row[13] == ("–" if p["p_meets"] is None else f"{100 * p['p_meets']:.1f}")
    # stage 1's requirements are the points' (tension's force with the safety factor)
    req = page.evaluate("() => ({f: Number(document.getElementById('rapid-tensile_force').value), "
                        "sf: Number(document.getElementById('rapid-safety_factor').value)})")
    assert body["points"][0]["force_at_least"] == pytest.approx(req["f"] * req["sf"])
    median = page.evaluate("() => Array.from(document.getElementById('plot-study')._fullData[2].y)")  # t99 [ms]
    assert median == pytest.approx([1e3 * p["t99"]["p50"] for p in result["result"]["points"]], rel=1e-9)
    assert 30 < min(median) and max(median) < 80  # ms on screen (Table 1's prototype: 40-60 ms)
    # the model's warnings at each point (e.g. a reversed central membrane while compression A fills), one per line
    shown = page.eval_on_selector_all("#study-notes li", "ls => ls.map(l => l.textContent)")
    want = [(p["mode"], n) for p in result["result"]["points"] for n in p["notes"]]
    assert want and len(shown) == len(want)
    assert all(line.endswith(n) and n.split(":")[0] in line for line, (_, n) in zip(shown, want, strict=True))
    screenshot(page, "14-tolerance-study")
    assert page.console_errors == []


def _run_study_in_page(page, server, kind, fields, rows):
    """Choose ``kind`` in the Studies tab, fill ``fields``, run it, wait for ``rows`` table rows; the result
    the page shows, and the same body's result from the API."""
    page.goto(server + "/")
    wait_ready(page)
    page.click("#tab-studies")
    page.select_option("#study-kind", kind)
    for selector, value in fields.items():
        if page.eval_on_selector(selector, "e => e.tagName") == "SELECT":
            page.select_option(selector, value)
        else:
            page.fill(selector, value)
    page.click("#run-study")
    page.wait_for_selector("#study-job:not([hidden])", timeout=30_000)
    page.wait_for_function(f"() => document.querySelectorAll('#study-table tbody tr').length === {rows}",
                           timeout=120_000)
    shown = page.evaluate("() => window.bifac3.lastStudy")
    return shown, _study(server, page.evaluate("() => window.bifac3.lastStudyBody"), seconds=120)["result"]


def test_a_sensitivity_study_shows_a_tornado_chart_of_its_indices(page, server):
    """Sobol indices of the tension force and t99 to the radii, angles and k (± 0.2 mm, 1 deg, 10 %): the
    bars on screen are the API's total and first-order indices, the largest at the top."""
    shown, api = _run_study_in_page(page, server, "sensitivity", {"#study-sens_samples": "128"}, rows=2 * 6)
    assert shown["outputs"] == api["outputs"]
    fig = page.evaluate("() => document.getElementById('plot-study')._fullData.map(t => ({name: t.name, x: "
                        "Array.from(t.x), y: Array.from(t.y)}))")
    total = [t for t in fig if t["name"] == "total ST"]
    for trace, output in zip(total, api["outputs"], strict=True):
        want = {n: v["ST"] for n, v in output["indices"].items()}
        assert dict(zip(trace["y"], trace["x"], strict=True)) == pytest.approx(want, rel=1e-12)
        assert trace["x"][-1] == max(trace["x"])  # the largest at the top of the tornado
    screenshot(page, "15-sensitivity-study")
    assert page.console_errors == []


def test_a_pareto_front_opens_a_design_when_a_point_is_clicked(page, server):
    """NSGA-II on stage 1's requirements: the scatter's points are the API's designs (outer diameter in mm
    against t99 in ms); clicking one puts its geometry in stage 2 and its conductance in stage 3."""
    page.goto(server + "/")
    wait_ready(page)
    page.click("#tab-studies")
    page.select_option("#study-kind", "pareto")
    page.fill("#study-population", "16")
    page.fill("#study-generations", "8")
    page.click("#run-study")
    page.wait_for_function("() => window.bifac3.lastStudy && window.bifac3.lastStudy.kind === 'pareto'",
                           timeout=120_000)
    shown = page.evaluate("() => window.bifac3.lastStudy")
    designs = shown["designs"]
    assert len(designs) >= 1
    xy = page.evaluate("() => { const t = document.getElementById('plot-study')._fullData[0]; "
                       "return [Array.from(t.x), Array.from(t.y)]; }")
    assert xy[0] == pytest.approx([d["outer_diameter"] * 1e3 for d in designs], rel=1e-12)
    assert xy[1] == pytest.approx([d["t99"] * 1e3 for d in designs], rel=1e-12)
    screenshot(page, "16-pareto-front")
    # open the last design of the front from its point
    pick = len(designs) - 1
    page.evaluate(f"() => document.getElementById('plot-study').emit('plotly_click', "
                  f"{{points: [{{customdata: {pick}}}]}})")
    page.wait_for_function("() => /Pareto front/.test(document.getElementById('status').textContent)")
    r_e = float(page.input_value("#detailed-r_e"))
    C = float(page.input_value("#identified-conductance_e"))
    assert r_e == pytest.approx(designs[pick]["r_e"] * 1e3, rel=1e-5)
    assert C == pytest.approx(designs[pick]["C"] / 1e-8, rel=1e-5)
    assert page.console_errors == []


def test_valve_sizing_shows_the_sized_ports_and_the_curve(page, server):
    """Targets of 50 ms (tension) and 20 ms (compression A): the table gives the API's sized conductances in
    dm^3/(s bar) and the check by the single step response; the curve on screen is the API's t99(C)."""
    shown, api = _run_study_in_page(page, server, "valves", {}, rows=2)
    rows = page.eval_on_selector_all("#study-table tbody tr", "rs => rs.map(r => [...r.cells].map(c => c.textContent))")
    for row, m in zip(rows, api["modes"], strict=True):
        assert row[4] == ", ".join(f"{p} {m['conductances'][p] / 1e-8:.3f}" for p in m["ports"])
        assert float(row[6]) == pytest.approx(m["target"] * 1e3, rel=0.01)
    curve = page.evaluate("() => { const t = document.getElementById('plot-study')._fullData[0]; "
                          "return [Array.from(t.x), Array.from(t.y)]; }")
    m = api["modes"][0]
    assert curve[0] == pytest.approx([c / 1e-8 for c in m["curve"]["C"]], rel=1e-12)
    assert curve[1] == pytest.approx([t * 1e3 for t in m["curve"]["t99"]], rel=1e-12)
    screenshot(page, "17-valve-sizing")
    assert page.console_errors == []


def test_a_study_error_is_shown_next_to_its_field(page, server):
    """Sobol's sample count must be a power of 2: the message sits under the sensitivity's own field (not
    under the tolerance study's hidden one); an angle half-width that straightens the fibres sits under
    the angle's field."""
    page.goto(server + "/")
    wait_ready(page)
    page.click("#tab-studies")
    page.select_option("#study-kind", "sensitivity")
    page.fill("#study-sens_samples", "30")
    page.click("#run-study")
    page.wait_for_function("() => document.getElementById('err-study-sens_samples').textContent.length > 0")
    assert "power of 2" in page.text_content("#err-study-sens_samples")
    assert page.get_attribute("#study-sens_samples", "aria-invalid") == "true"
    page.fill("#study-sens_samples", "64")
    page.fill("#study-sens_angle", "80")
    page.click("#run-study")
    page.wait_for_function("() => document.getElementById('err-study-sens_angle').textContent.length > 0")
    assert "pi/2" in page.text_content("#err-study-sens_angle")
    # the browser logs the two refused requests, and nothing else
    assert all("status of 422" in e for e in page.console_errors) and len(page.console_errors) == 2


def test_a_tolerance_study_draws_the_identified_parameters_from_the_last_loop(page, server, tmp_path):
    """After the loop, the tolerance study can take the identified parameters from its final fit: centred on
    the fitted values, drawn jointly with cov_ij = rho_ij se_i se_j (recomputed here from the report the API
    gives for the same CSV); the drawn k's spread is the fit's standard error (Monte Carlo, 4000 draws), seen
    through the spread of the tension force k (L - L_f + c_m) it moves."""
    from .test_dashboard import campaign_csv

    page.goto(server + "/")
    wait_ready(page)
    assert page.is_disabled("#study-use_loop")
    bench = tmp_path / "bench.csv"
    bench.write_text(campaign_csv())
    page.click("#tab-data")
    page.set_input_files("#csv-file", str(bench))
    page.wait_for_function("() => window.bifac3.lastLoopReport", timeout=120_000)
    report = page.evaluate("() => window.bifac3.lastLoopReport")
    page.click("#tab-studies")
    assert not page.is_disabled("#study-use_loop")
    assert "N/mm" in page.inner_text("#study-loop-name")
    page.check("#study-use_loop")
    assert page.is_disabled("#study-tol_k")  # replaced by the fit's covariance
    page.fill("#study-samples", "4000")
    page.click("#run-study")
    page.wait_for_function("() => document.querySelectorAll('#study-table tbody tr').length === 3", timeout=120_000)
    body = page.evaluate("() => window.bifac3.lastStudyBody")
    fit = report["final"]
    names = body["covariance"]["names"]
    assert names == [n for n in ("k", "c_m", "c_e", "c_c") if n in fit["stderr"]] and "k" in names
    at = [fit["correlation"]["names"].index(n) for n in names]
    for i, a in enumerate(names):
        assert body["identified"][a] == pytest.approx(fit["params"][a], rel=1e-12)
        assert "k" not in body["tolerances"]
        for j, b in enumerate(names):
            rho = 1.0 if i == j else fit["correlation"]["matrix"][at[i]][at[j]]
            assert body["covariance"]["matrix"][i][j] == pytest.approx(rho * fit["stderr"][a] * fit["stderr"][b],
                                                                       rel=1e-9)
    # the same study with only k drawn (no geometry tolerances): the force spread is that of k
    only_k = {**body, "tolerances": {}, "covariance": {"names": ["k"], "matrix": [[fit["stderr"]["k"] ** 2]]},
              "points": body["points"][:1]}
    job = _study(server, only_k)
    force = job["result"]["points"][0]["force"]
    g = body["geometry"]
    lever = abs(body["points"][0]["L"] - min(g["L_fe"], g["L_fc"]) + body["identified"]["c_m"])
    assert force["std"] == pytest.approx(fit["stderr"]["k"] * lever, rel=0.1)
    screenshot(page, "15-tolerance-from-loop")
    assert page.console_errors == []
