// Every dashboard figure is built here, once. Figures built by the server (the measured-data loop)
// arrive as Plotly JSON and are only rendered (showFigure).
import { fromSI, getPressureUnit, fmt } from "./units.js";

const MODES = {
  tension: { label: "tension", color: "#1f77b4", dash: "solid", symbol: "circle" },
  compression_a: { label: "compression A", color: "#d62728", dash: "dash", symbol: "square" },
  compression_b: { label: "compression B", color: "#2ca02c", dash: "dot", symbol: "diamond" },
};
/** The name a mode is shown by, in every figure and table. */
export function modeLabel(mode) {
  return (MODES[mode] || { label: mode }).label;
}
const DASHES = ["solid", "dash", "dot", "dashdot", "longdash"];
const CONFIG = { responsive: true, displaylogo: false, modeBarButtonsToRemove: ["sendDataToCloud"] };

const LEGEND_MAX = 8;
/** Series beyond which a figure's legend becomes a toggle list under it (the plot keeps its size). */
const DARK = window.matchMedia ? window.matchMedia("(prefers-color-scheme: dark)") : null;

function layout(xTitle, yTitle, extra = {}) {
  return {
    margin: { l: 65, r: 15, t: 30, b: 55 },
    xaxis: { title: { text: xTitle }, zeroline: false }, yaxis: { title: { text: yTitle } },
    legend: { orientation: "h", y: -0.25 }, hovermode: "closest", ...extra,
  };
}

/** Text a user typed, for a Plotly label: Plotly renders tags in names and titles (a link would
 * become clickable), so every character that could start markup is given as an entity. */
export function textOnly(text) {
  return String(text).replace(/&/g, "&amp;").replace(/</g, "&lt;").replace(/>/g, "&gt;");
}

/** The colours of the page's theme (light, or dark when the system prefers it), for a layout. */
function themeOf() {
  const dark = Boolean(DARK && DARK.matches);
  return dark ? { bg: "#1f2126", fg: "#e8e8ea", grid: "#3a3d44" } : { bg: "#ffffff", fg: "#1d1d1f", grid: "#e5e5e5" };
}

function themed(lay) {
  const c = themeOf();
  const out = { ...lay, paper_bgcolor: c.bg, plot_bgcolor: c.bg, font: { ...(lay.font || {}), color: c.fg } };
  for (const ax of ["xaxis", "yaxis", "yaxis2"]) {
    out[ax] = { ...(lay[ax] || {}), gridcolor: c.grid, linecolor: c.grid, zerolinecolor: c.grid };
  }
  return out;
}

/** Follow a change of the system's theme: every plot on the page is re-coloured. */
export function followTheme(root = document) {
  if (!DARK) return;
  DARK.addEventListener("change", () => {
    for (const el of root.querySelectorAll(".js-plotly-plot")) Plotly.relayout(el, themed(el.layout));
  });
}

const DASH_CSS = { solid: "solid", dash: "dashed", dot: "dotted", dashdot: "dashed", longdash: "dashed" };

/** A figure with many series lists them under the plot as toggles (the label a user's text, as
 * text), instead of a Plotly legend that would squeeze the plot. */
function legendList(el, data) {
  let list = document.getElementById(`${el.id}-legend`);
  const shown = data.filter((t) => t.showlegend !== false);
  if (shown.length <= LEGEND_MAX) { if (list) list.remove(); return false; }
  if (!list) {
    list = document.createElement("ul");
    list.id = `${el.id}-legend`;
    list.className = "legend-list";
    list.setAttribute("aria-label", "Series of the plot: untick to hide");
    el.after(list);
  }
  list.innerHTML = "";
  data.forEach((t, k) => {
    if (t.showlegend === false) return;
    const li = document.createElement("li");
    const label = document.createElement("label");
    const cb = document.createElement("input");
    cb.type = "checkbox";
    cb.checked = t.visible !== "legendonly" && t.visible !== false;
    cb.addEventListener("change", () => Plotly.restyle(el, { visible: cb.checked ? true : "legendonly" }, [k]));
    const swatch = document.createElement("span");
    swatch.className = "swatch";
    swatch.style.borderTopStyle = DASH_CSS[(t.line && t.line.dash) || "solid"] || "solid";
    swatch.style.borderTopColor = (t.line && t.line.color) || (t.marker && t.marker.color) || "currentColor";
    const text = document.createElement("span");
    text.textContent = (t.meta && t.meta.label) || t.name;
    label.append(cb, swatch, text);
    li.appendChild(label);
    list.appendChild(li);
  });
  return true;
}

function render(id, data, lay) {
  const el = document.getElementById(id);
  const asList = legendList(el, data);
  return Plotly.react(el, data, themed(asList ? { ...lay, showlegend: false, margin: { ...lay.margin, b: 55 } } : lay),
                      CONFIG);
}

export function rapidRegion(id, out, chosen) {
  const r = out.r.map((v) => v * 1e3);
  const Lf = out.L_f.map((v) => v * 1e3);
  // 2: feasible (the starting geometry passes with the ideal model too); 1: with the simplified model only
  const simplified = out.simplified_feasible || out.feasible;
  const z = out.L_f.map((_, j) => out.r.map((_, i) => (out.feasible[i][j] ? 2 : simplified[i][j] ? 1 : 0)));
  const text = z.map((row) => row.map((v) => ["infeasible", "simplified model only (fails the ideal check)",
                                                "feasible"][v]));
  const data = [{
    type: "heatmap", x: r, y: Lf, z, text, name: "feasible", showscale: false, hoverongaps: false,
    colorscale: [[0, "rgba(127,127,127,0.08)"], [0.5, "#c6dbef"], [1, "#4292c6"]], zmin: 0, zmax: 2,
    hovertemplate: "r = %{x:.2f} mm<br>L_f = %{y:.2f} mm<br>%{text}<extra></extra>",
  }];
  if (out.recommendation) {
    data.push({ type: "scatter", mode: "markers", name: "recommended", x: [out.recommendation.r * 1e3],
                y: [out.recommendation.L_f * 1e3], marker: { symbol: "star", size: 16, color: "#e6550d" } });
  }
  if (chosen) {
    data.push({ type: "scatter", mode: "markers", name: "chosen", x: [chosen.r * 1e3], y: [chosen.L_f * 1e3],
                marker: { symbol: "x", size: 14, color: "#31a354", line: { width: 2 } } });
  }
  return render(id, data, layout("connection radius r [mm]", "fibre length L_f [mm]",
                                 { xaxis: { type: "log", title: { text: "connection radius r [mm]" } },
                                   yaxis: { type: "log", title: { text: "fibre length L_f [mm]" } } }));
}

export function figure10(id, curves) {
  const data = [];
  curves.delta.forEach((d, k) => {
    for (const mode of ["tension", "compression_b"]) {
      // the mode by its marker, delta by the dash: every series tells itself apart without colour
      data.push({ type: "scatter", mode: "lines+markers", x: curves.x, y: curves[mode][k],
                  name: `${MODES[mode].label}, δ = ${fmt(d, 3)}`,
                  line: { color: MODES[mode].color, dash: DASHES[k % DASHES.length], width: k === 0 ? 3 : 1.5 },
                  marker: { symbol: MODES[mode].symbol, size: 6, maxdisplayed: 10 } });
    }
  });
  data.push({ type: "scatter", mode: "lines", x: curves.x, y: curves.compression_a[0], name: "compression A (all δ)",
              line: { color: MODES.compression_a.color, dash: "dash" } });
  return render(id, data, layout("L / L_f [-]", "F / (p A) [-]", { yaxis: { title: { text: "F / (p A) [-]" },
                                                                          range: [-2, 6] } }));
}

/** The curves of a characteristic answer; ``designName`` (a user's text) marks an overlaid design. */
function modeCurves(out, designName = null, dash = null, opacity = 1) {
  const data = [];
  for (const [mode, list] of Object.entries(out.curves)) {
    list.forEach((c, k) => {
      const base = `${MODES[mode].label}, ${fmt(fromSI(c.pressure, "pressure"), 3)} ${getPressureUnit()}`;
      data.push({ type: "scatter", mode: "lines+markers", x: c.L.map((v) => v * 1e3), y: c.F,
                  name: designName === null ? base : `${base} (${textOnly(designName)})`,
                  meta: { label: designName === null ? base : `${base} (${designName})` },
                  line: { color: MODES[mode].color, dash: dash || DASHES[k % DASHES.length] }, opacity,
                  marker: { symbol: MODES[mode].symbol, size: 4, maxdisplayed: 12 } });
    });
  }
  return data;
}

/** The force window of the working ranges of ``outs`` (answers with `curves` and `force_range`),
 * padded, and the extent of their curves in L [mm]. */
function forceWindow(outs) {
  let xmin = Infinity, xmax = -Infinity, fmin = 0, fmax = 0;
  for (const out of outs) {
    const lo = out.force_range.L_min * 1e3, hi = out.force_range.L_max * 1e3;
    for (const list of Object.values(out.curves)) {
      for (const c of list) {
        c.L.forEach((L, k) => {
          const x = L * 1e3;
          xmin = Math.min(xmin, x); xmax = Math.max(xmax, x);
          if (x >= lo && x <= hi && Number.isFinite(c.F[k])) { fmin = Math.min(fmin, c.F[k]); fmax = Math.max(fmax, c.F[k]); }
        });
      }
    }
  }
  const pad = 0.08 * (fmax - fmin || 1);
  return { range: [fmin - pad, fmax + pad], xmin, xmax };
}

/** Shading of what lies outside the working range (below the tensile stroke, the singular end), and
 * a force axis fitted to the working range: the full curves stay, autoscale (double click) shows them. */
function workingRange(out, yTitle) {
  const fr = out.force_range;
  if (!fr) return layout("plate distance L [mm]", yTitle);
  const lo = fr.L_min * 1e3, hi = fr.L_max * 1e3;
  const { range, xmin, xmax } = forceWindow([out]);
  const band = (x0, x1, text) => ({ type: "rect", xref: "x", yref: "paper", x0, x1, y0: 0, y1: 1, line: { width: 0 },
                                    fillcolor: "rgba(120,120,120,0.15)", layer: "below", label: { text, font: { size: 10 } } });
  const shapes = [];
  if (xmin < lo) shapes.push(band(xmin, lo, "outside the stroke"));
  if (xmax > hi) shapes.push(band(hi, xmax, "near L_f"));
  return layout("plate distance L [mm]", yTitle, { shapes, yaxis: { title: { text: yTitle }, range } });
}

export function detailedCurves(id, out, overlays = []) {
  let data = modeCurves(out);
  for (const o of overlays) data = data.concat(modeCurves(o.out, o.name, "dot", 0.6));
  return render(id, data, workingRange(out, "force F [N] (tension > 0)"));
}

/** The compared designs' characteristics: each design its dash, each mode its colour and marker. */
export function compareCurves(id, designs) {
  let data = [];
  designs.forEach((d, k) => {
    data = data.concat(modeCurves(d.out, d.name, DASHES[k % DASHES.length]));
  });
  const yTitle = "force F [N] (tension > 0)";
  return render(id, data, layout("plate distance L [mm]", yTitle,
                                 { yaxis: { title: { text: yTitle }, range: forceWindow(designs.map((d) => d.out)).range } }));
}

export function detailedLoss(id, out) {
  const c = out.tension_comparison;
  return render(id, [
    { type: "scatter", mode: "lines", x: c.x, y: c.ideal, name: "ideal model (eq. 16)", line: { color: "#1f77b4" } },
    { type: "scatter", mode: "lines", x: c.x, y: c.rapid, name: "rapid estimate (eq. 13)",
      line: { color: "#555", dash: "dash" } },
  ], layout("L / L_f [-]", "F / (p A) in tension [-]"));
}

export function bifac2(id, out) {
  const b = out.bifac2;
  const L = b.L.map((v) => v * 1e3);
  const a = out.curves.compression_a[0];
  return render(id, [
    { type: "scatter", mode: "lines", x: L, y: b.tension, name: "tension (both)", line: { color: MODES.tension.color } },
    { type: "scatter", mode: "lines", x: L, y: b.compression, name: "BiFAC2 compression",
      line: { color: "#555", dash: "dot" } },
    { type: "scatter", mode: "lines", x: a.L.map((v) => v * 1e3), y: a.F, name: "BiFAC3 compression A",
      line: { color: MODES.compression_a.color, dash: "dash" } },
  ], layout("plate distance L [mm]", "force F [N]"));
}

export function identifiedCurves(id, out) {
  return render(id, modeCurves(out), workingRange(out, "force F [N] (tension > 0)"));
}

export function stepResponses(id, responses) {
  const data = [];
  const shapes = [];
  for (const [mode, r] of Object.entries(responses)) {
    const span = r.F_final - r.F_initial || 1;
    data.push({ type: "scatter", mode: "lines", x: r.t.map((v) => v * 1e3), y: r.F.map((F) => (F - r.F_initial) / span),
                name: `${MODES[mode].label}: t99 = ${fmt(r.t99 * 1e3, 3)} ms`,
                line: { color: MODES[mode].color, dash: MODES[mode].dash } });
    shapes.push({ type: "line", x0: r.t99 * 1e3, x1: r.t99 * 1e3, y0: 0, y1: 1.05, line: { color: MODES[mode].color, dash: "dot" } });
  }
  const tMax = 2.5 * Math.max(...Object.values(responses).map((r) => r.t99)) * 1e3;
  return render(id, data, layout("time [ms]", "(F - F_0) / (F_final - F_0) [-]",
                                 { shapes, xaxis: { title: { text: "time [ms]" }, range: [0, tMax] } }));
}

export function loadSimulation(id, sim) {
  const t = sim.t;
  return render(id, [
    { type: "scatter", mode: "lines", x: t, y: sim.L.map((v) => v * 1e3), name: "plate distance L [mm]",
      line: { color: "#1f77b4" } },
    { type: "scatter", mode: "lines", x: t, y: sim.F, name: "actuator force F [N]", yaxis: "y2",
      line: { color: "#d62728", dash: "dash" } },
  ], layout("time [s]", "L [mm]", { yaxis2: { title: { text: "F [N]" }, overlaying: "y", side: "right" },
                                    margin: { l: 65, r: 65, t: 30, b: 55 } }));
}

export function showFigure(id, fig) {
  return Plotly.react(document.getElementById(id), fig.data, themed(fig.layout || {}), CONFIG);
}

// Export of every plot: PNG, SVG and the CSV of its curves. Text cells are quoted, and a leading
// = + - @ is escaped with a quote so that a spreadsheet never runs a cell as a formula.
function cell(text) {
  let t = String(text).replace(/"/g, "'");
  if (/^[=+\-@\t\r]/.test(t)) t = `'${t}`;
  return `"${t}"`;
}

export function csvOfPlot(el) {
  const rows = ["trace,x,y"];
  for (const tr of el.data || []) {
    if (tr.type === "heatmap") {
      tr.y.forEach((y, j) => tr.x.forEach((x, i) => rows.push(`${cell(tr.name)},${x},${y},${tr.z[j][i]}`)));
      rows[0] = "trace,x,y,z";
      continue;
    }
    const name = (tr.meta && tr.meta.label) || tr.name;
    (tr.x || []).forEach((x, i) => rows.push(`${cell(name)},${x},${tr.y[i]}`));
  }
  return rows.join("\n") + "\n";
}

export function installTools(root = document) {
  for (const box of root.querySelectorAll(".plot-tools")) {
    if (box.childElementCount) continue;
    const id = box.dataset.plot;
    for (const [label, kind] of [["PNG", "png"], ["SVG", "svg"], ["CSV", "csv"]]) {
      const b = document.createElement("button");
      b.type = "button";
      b.textContent = `Export ${label}`;
      b.setAttribute("aria-label", `Export ${label} of ${id.replace("plot-", "").replace(/-/g, " ")}`);
      b.addEventListener("click", () => {
        const el = document.getElementById(id);
        if (kind === "csv") {
          const a = document.createElement("a");
          a.href = URL.createObjectURL(new Blob([csvOfPlot(el)], { type: "text/csv" }));
          a.download = `${id}.csv`;
          a.click();
        } else {
          Plotly.downloadImage(el, { format: kind, filename: id, width: 1000, height: 600 });
        }
      });
      box.appendChild(b);
    }
  }
}
