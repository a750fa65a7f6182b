"""A saved design's printable report (GET /api/v1/designs/{id}/report, ``bifac3 report``).

The figures come from :func:`app.services.designs.summarise` (the design read again and
:func:`bifac3_model.design.summary.design_summary`); this module writes the page. The page is built with
``html.escape`` around every value, what the user typed (name, notes) above all. Its two plots are
drawn in the browser by the dashboard's own functions (static/js/plots.js) from ``static/js/report.js``,
with the data the page embeds in a ``<script type="application/json">``: served, the scripts are files of
this origin (the Content-Security-Policy allows no inline script); as a file (``bifac3 report``),
plotly.js and the three modules are inlined so that it opens with no server.
"""

from __future__ import annotations

import html
import json
import math
import re
from datetime import UTC, datetime
from urllib.parse import quote

import bifac3_model as bm
from bifac3_model.design.summary import DesignSummary

from .answers import detailed_out, step_out
from .assets import PLOTLY_JS, STATIC_DIR
from .schemas import DesignExport, DetailedIn, GeometryIn
from .services.design import detailed_characteristics
from .services.designs import summarise
from .units import UNITS
from .version import package_version

MM, KPA, MS = UNITS["length"]["mm"], UNITS["pressure"]["kPa"], UNITS["time"]["ms"]
SHOWN = {"m": ("mm", MM), "Pa": ("kPa", KPA), "s": ("ms", MS), "N": ("N", 1.0)}
"""SI unit -> (unit shown in the report, its factor to SI)."""
CRITERIA = {
    "tensile_force": "tensile force over the stroke",
    "compressive_force": "push over the stroke",
    "outer_diameter": "outer diameter",
    "length": "length L_max",
    "response_time": "response time t99",
    "valid_over_stroke": "model valid over the stroke",
    "stroke": "stroke fits in the geometry",
}
"""Criterion of :func:`bifac3_model.design.detailed.check_design` -> how the report names it."""
MODE_LABELS = {"tension": "tension", "compression_a": "compression A", "compression_b": "compression B"}
REPORT_JS = ("units.js", "plots.js", "report.js")
"""The modules of static/js the report's plots need, in the order an inlined copy defines them."""
_IMPORT = re.compile(r"^import\s[^;]*;[ \t]*\n", re.MULTILINE)
_EXPORT = re.compile(r"^export\s+", re.MULTILINE)


def safe_filename(name: str) -> str:
    """A design's name as a file name: letters, digits, - and _ kept, anything else _, 80 at most."""
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)[:80] or "design"


def content_disposition(name: str, suffix: str) -> str:
    """An attachment's Content-Disposition for a design's name (RFC 6266): an ASCII ``filename``
    for old clients and the name itself, UTF-8 percent-encoded, as ``filename*`` (RFC 5987): a
    header must be Latin-1, and a name like 'Δ' made the export answer 500."""
    full = safe_filename(name) + suffix
    ascii_name = "".join(c if c.isascii() else "_" for c in full)
    return f"attachment; filename=\"{ascii_name}\"; filename*=UTF-8''{quote(full, safe='')}"


def export_json(design: dict) -> str:
    """The design as GET /designs/{id}/export gives it."""
    return DesignExport(name=design["name"], content=design["content"],
                        exported_at=datetime.now(UTC).isoformat()).model_dump_json(indent=2)


# --- the page -------------------------------------------------------------------------------


def _e(value) -> str:
    return html.escape(str(value), quote=True)


def _num(value, digits: int = 4) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{value:.{digits}g}"


def _shown(value, si_unit: str, digits: int = 4) -> str:
    """``value`` [``si_unit``] in the report's unit, with the unit."""
    if value is None:
        return "–"
    unit, factor = SHOWN.get(si_unit, (si_unit, 1.0))
    return f"{_num(value / factor, digits)} {unit}".rstrip()


def _table(head: list[str], rows: list[list[str]], caption: str = "", cls: str = "") -> str:
    """A table of already escaped cells."""
    cap = f"<caption>{caption}</caption>" if caption else ""
    th = "".join(f"<th scope=\"col\">{h}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    return f'<table class="{cls}">{cap}<thead><tr>{th}</tr></thead><tbody>{body}</tbody></table>'


def _requirements(req) -> str:
    if req is None:
        return "<p>No requirements are saved with this design: nothing to check (stage 1 sets them).</p>"
    rows = [
        ("tensile force over the stroke", _shown(req.tensile_force, "N")),
        ("working stroke", _shown(req.stroke, "m")),
        ("push over the stroke", _shown(req.compressive_force, "N") if req.compressive_force else "none"),
        ("compression mode", MODE_LABELS[req.compression_mode]),
        ("supply pressure", _shown(req.supply_pressure, "Pa")),
        ("largest outer diameter", _shown(req.max_outer_diameter, "m") if req.max_outer_diameter else "no limit"),
        ("largest length", _shown(req.max_length, "m") if req.max_length else "no limit"),
        ("longest working L / L_f", _num(req.max_reduced_length)),
        ("safety factor on the forces", _num(req.safety_factor)),
        ("response time t99", _shown(req.response_time, "s") if req.response_time else "none"),
        ("rapid-design criterion", req.criterion.replace("_", " ")),
    ]
    return _table(["requirement", "value"], [[_e(a), _e(b)] for a, b in rows], cls="requirements")


def _verdict(check) -> str:
    if check.passed:
        return '<p class="verdict pass"><strong>PASS</strong>: every requirement is met over the working stroke.</p>'
    failing = ", ".join(CRITERIA.get(c.name, c.name) for c in check.criteria if not c.passed)
    return f'<p class="verdict fail"><strong>FAIL</strong>: {_e(failing)}.</p>'


def _check(check, title: str, note_if_none: str) -> str:
    if check is None:
        return f"<h3>{_e(title)}</h3><p>{_e(note_if_none)}</p>"
    rows = []
    for c in check.criteria:
        result = '<span class="pass">PASS</span>' if c.passed else '<span class="fail">FAIL</span>'
        rows.append([_e(CRITERIA.get(c.name, c.name)), _e(_shown(c.required, c.unit)),
                     _e(_shown(c.achieved if math.isfinite(c.achieved) else None, c.unit)),
                     _e(f"{100 * c.margin:+.1f} %" if math.isfinite(c.margin) else "–"),
                     _e(_shown(c.at_L, "m")), result])
    notes = "".join(f"<li>{_e(n)}</li>" for n in check.notes)
    return (f"<h3>{_e(title)}</h3>{_verdict(check)}"
            + _table(["criterion", "required", "achieved", "margin", "decided at L", "result"], rows, cls="check")
            + (f'<ul class="check-notes">{notes}</ul>' if notes else ""))


def _geometry(g: bm.Geometry, source: str) -> str:
    names = {"r_e": "connection radius of the external membrane r_e",
             "r_i": "connection radius of the intermediate membrane r_i",
             "r_c": "connection radius of the central membrane r_c",
             "L_fe": "fibre length of the external membrane L_fe", "L_fc": "fibre length of the central membrane L_fc"}
    rows = [[_e(names[k]), _e(_shown(v, "m"))] for k, v in g.as_dict().items()]
    return _table(["dimension", "value"], rows, caption=f"from {_e(source)}", cls="geometry")


def _figures(s: DesignSummary) -> str:
    env, f = s.envelope, s.forces
    at_min = f", L = {_e(_shown(env.L_min, 'm'))}" if env else ""
    rows = [
        [f"outer diameter (at the shortest working length{at_min})",
         _e(_shown(env.outer_diameter, "m") if env else "–")],
        ["length (longest working plate distance L_max)", _e(_shown(env.length, "m") if env else "–")],
        ["tensile stroke, ideal model", _e(_shown(s.stroke, "m"))],
    ]
    if f is not None:
        at = f"at {_e(_shown(f.pressure, 'Pa'))} over the working stroke, ideal model"
        rows += [[f"smallest tensile force {at}", _e(_shown(f.min_tensile, "N"))],
                 [f"smallest push, {_e(MODE_LABELS[f.compression_mode])}, {at}", _e(_shown(f.min_compressive, "N"))]]
    table = _table(["figure", "value"], rows, cls="figures")
    steps = s.steps
    step_rows = [[_e(MODE_LABELS[m]), _e(_shown(r.t99, "s", 3) if r is not None else "did not settle"),
                  _e(_shown(r.F_final, "N") if r is not None else "–")] for m, r in steps.responses.items()]
    caption = (f"isometric supply step from ambient to {_e(_shown(steps.pressure, 'Pa'))} at "
               f"L = {_e(_shown(steps.L, 'm'))} (L / L_f = {_e(_num(steps.L / s.geometry.L_f, 3))}), identified "
               "model and supply")
    return table + _table(["mode", "t99", "final force"], step_rows, caption=caption, cls="steps")


def _ranges(w) -> str:
    unit = {"L": "m", "t": "s"}.get(w.axis)
    if unit is None:
        return ", ".join(f"points {a:g}–{b:g}" for a, b in w.ranges) or f"{w.count} points"
    factor_unit, factor = SHOWN[unit]
    return ", ".join(f"{_num(a / factor)}–{_num(b / factor)} {factor_unit}" for a, b in w.ranges)


def _labelled(source: str) -> str:
    """A warning's source with the modes named as in the figures ("step, compression A")."""
    for mode, label in MODE_LABELS.items():
        source = source.replace(mode, label)
    return source


def _warnings(s: DesignSummary) -> str:
    if not s.warnings:
        return "<p>None: every point computed lies where the model holds.</p>"
    rows = [[f"<code>{_e(w.code)}</code>", _e(_labelled(source)), _e(w.message), _e(_ranges(w))]
            for w, source in zip(s.warnings, s.warning_sources, strict=True)]
    return _table(["code", "where", "message", "ranges"], rows, cls="warnings")


def _notes(s: DesignSummary, notes: list[str], user_notes: str) -> str:
    items = "".join(f"<li>{_e(n)}</li>" for n in (*s.notes, *notes)) or "<li>none</li>"
    user = (f'<h3>Designer\'s notes</h3><div class="user-notes">{_e(user_notes)}</div>' if user_notes.strip()
            else "")
    return f'<ul class="notes">{items}</ul>{user}'


def _json_script(data) -> str:
    """``data`` as the text of a <script type="application/json">: ``</`` written ``<\\/`` (and
    ``<!--`` ``\\u003c!--``) so that nothing in it can end the element or change how it is read."""
    text = json.dumps(_json_safe(data), allow_nan=False, separators=(",", ":"))
    return text.replace("<!--", "\\u003c!--").replace("</", "<\\/")


def _json_safe(value):
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def plot_data(s: DesignSummary) -> tuple[dict, list[str]]:
    """What report.js draws: the /detailed/characteristics answer at the requirement's pressure
    (else the steps'), the /identified/step answers of the steps that settled, the unit table;
    with notes on what could not be drawn."""
    notes = []
    try:
        body = DetailedIn(geometry=GeometryIn(**s.geometry.as_dict()), pressures=[data_pressure(s)])
        curves = detailed_out(detailed_characteristics(body.geometry.build(), body.pressures, body.n_points))
        curves = curves.model_dump(mode="json")
    except bm.Bifac3Error as exc:
        curves = None
        notes.append(f"characteristic plot: not computed ({exc})")
    steps = {m: step_out(r).model_dump(mode="json") for m, r in s.steps.responses.items() if r is not None}
    if not steps:
        notes.append("step-response plot: no step settled")
    return {"characteristics": curves, "steps": steps, "units": UNITS}, notes


def inline_scripts() -> str:
    """static/js's units.js, plots.js and report.js as one module for an inline <script>: their
    import lines dropped (all three are in it), ``export`` words dropped."""
    parts = []
    for name in REPORT_JS:
        text = (STATIC_DIR / "js" / name).read_text(encoding="utf-8")
        parts.append(f"// --- {name}\n" + _EXPORT.sub("", _IMPORT.sub("", text)))
    return _script_text("\n".join(parts))


def _script_text(js: str) -> str:
    if re.search(r"</script|<!--", js, re.IGNORECASE):
        raise RuntimeError("a script to inline contains '</script' or '<!--', which would end or change the element")
    return js


def report_html(design: dict, *, standalone: bool = False, root_path: str = "") -> str:
    """The printable page of a stored ``design``: served (scripts and style from this origin, under
    ``root_path``) or ``standalone`` (one file: style, plotly.js and the plot code inlined)."""
    inputs, s = summarise(design)
    data, plot_notes = plot_data(s)
    name = design["name"]
    root = root_path.rstrip("/")
    if standalone:
        head = (f"<style>\n{(STATIC_DIR / 'css' / 'report.css').read_text(encoding='utf-8')}</style>\n"
                f"<script>{_script_text(PLOTLY_JS.read_text(encoding='utf-8'))}</script>")
        tail = f'<script type="module">\n{inline_scripts()}</script>'
        toolbar = ""
    else:
        head = (f'<link rel="stylesheet" href="{_e(root)}/css/report.css">\n'
                f'<link rel="icon" href="{_e(root)}/favicon.svg" type="image/svg+xml">\n'
                f'<script src="{_e(root)}/vendor/plotly.min.js" defer></script>\n'
                f'<script type="module" src="{_e(root)}/js/report.js"></script>')
        tail = ""
        toolbar = f'<a href="{_e(root)}/">BiFAC3 design explorer</a>'
    generated = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    req = s.requirements
    check_none = "Not computed: " + ("the design has no requirements." if req is None else "see the notes.")
    body = f"""<header>
<nav class="toolbar no-print">{toolbar}<button type="button" id="print-report">Print or save as PDF</button></nav>
<p class="kicker">BiFAC3 design report</p>
<h1 id="design-name">{_e(name)}</h1>
<p class="meta">Design <code>{_e(design["id"])}</code>, version {_e(design["version"])}. Computed by bifac3
{_e(package_version())} on {_e(generated)}. SI inside; shown in mm, kPa, N and ms.</p>
</header>
<main>
<section id="requirements"><h2>Requirements</h2>{_requirements(req)}</section>
<section id="check"><h2>Check against the requirements</h2>
<p class="note">At the requirement's supply pressure over the working stroke, L from L_max &minus; stroke to
L_max = max L/L_f &times; L_f (POST /api/v1/detailed/check).</p>
{_check(s.check, "Ideal model (eq. 16)", check_none)}
{_check(s.check_identified, "Identified model (eq. 21) and supply, with the response time", check_none)}
</section>
<section id="geometry"><h2>Geometry</h2>{_geometry(s.geometry, inputs.geometry_source)}</section>
<section id="figures"><h2>Envelope, stroke, forces, response times</h2>{_figures(s)}</section>
<section id="plots"><h2>Characteristics and step responses</h2>
<figure class="plot-figure"><div id="plot-report-curves" class="plot"></div>
<figcaption>Characteristics of the three modes at {_e(_shown(data_pressure(s), "Pa"))}, ideal model (shaded:
outside the working range).</figcaption></figure>
<figure class="plot-figure"><div id="plot-report-steps" class="plot"></div>
<figcaption>Isometric step responses, normalised force; dotted: t99.</figcaption></figure>
</section>
<section id="warnings"><h2>Validity warnings</h2>{_warnings(s)}</section>
<section id="notes"><h2>Notes</h2>{_notes(s, plot_notes, inputs.content.notes)}</section>
<section id="inputs"><h2>Inputs to reproduce</h2>
<p class="note">The design as exported (GET /api/v1/designs/{{id}}/export): import it in the dashboard
(Designs) or with POST /api/v1/designs/import to recompute every figure above.</p>
<pre class="inputs">{_e(export_json(design))}</pre></section>
</main>
<script type="application/json" id="report-data">{_json_script(data)}</script>
{tail}"""
    return f"""<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{_e(name)} &ndash; BiFAC3 design report</title>
{head}
</head>
<body>
{body}
</body>
</html>
"""


def data_pressure(s: DesignSummary) -> float:
    """The pressure of the characteristic plot: the requirement's, else the steps'."""
    return s.requirements.supply_pressure if s.requirements else s.steps.pressure

