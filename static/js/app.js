// The design explorer: forms -> REST API -> plots. The whole state lives in the URL hash.
import * as api from "./api.js";
import { installHelp } from "./help.js";
import * as plots from "./plots.js";
import { fmt, fromSI, getPressureUnit, loadUnits, setPressureUnit, toSI } from "./units.js";

const $ = (id) => document.getElementById(id);
const TABS = ["rapid", "detailed", "identified", "data", "studies", "designs"];
const state = {
  tab: "rapid", unit: "kPa", chosen: null, effects: [], supplyModel: null, datasetId: "", overlays: [], compare: [],
  rapid: null, detailed: null, identified: null, load: null,
};
const timing = { lastInputAt: 0, lastRender: {} };
window.bifac3 = { state, timing };  // for the end-to-end tests and the curious

// --- forms <-> SI values --------------------------------------------------------------------

function readForm(formId) {
  const out = {};
  for (const el of $(formId).querySelectorAll("input, select")) {
    const q = el.dataset.quantity;
    if (el.tagName === "SELECT" || !q) {
      out[el.name] = el.type === "number" ? (el.value === "" ? null : Number(el.value)) : el.value;
    } else if (q === "pressure-list") {
      out[el.name] = el.value.split(/[,; ]+/).filter(Boolean).map((v) => toSI(Number(v), "pressure"));
    } else {
      out[el.name] = el.value === "" ? null : toSI(Number(el.value), q, el.dataset.unit);
    }
  }
  return out;
}

function writeForm(formId, values) {
  if (!values) return;
  for (const el of $(formId).querySelectorAll("input, select")) {
    if (!(el.name in values)) continue;
    const v = values[el.name];
    const q = el.dataset.quantity;
    if (el.tagName === "SELECT" || !q) el.value = v === null ? "" : v;
    else if (q === "pressure-list") el.value = v.map((p) => fmt(fromSI(p, "pressure"), 4)).join(", ");
    else el.value = v === null ? "" : fmt(fromSI(v, q, el.dataset.unit), 6);
  }
}

function clearErrors(formId) {
  for (const e of $(formId).querySelectorAll(".error")) e.textContent = "";
  for (const e of $(formId).querySelectorAll("[aria-invalid]")) e.removeAttribute("aria-invalid");
}

/** A server message (SI: m, Pa, m^3) in the units on screen (mm, the pressure unit, cm^3). */
function inUserUnits(text) {
  const num = "(-?\\d+(?:\\.\\d+)?(?:e[-+]?\\d+)?)";
  return String(text)
    .replace(new RegExp(`${num} m\\^3(?![\\w/])`, "g"), (_, v) => `${fmt(Number(v) * 1e6, 4)} cm^3`)
    .replace(new RegExp(`${num} m(?![\\w^/])`, "g"), (_, v) => `${fmt(Number(v) * 1e3, 4)} mm`)
    .replace(new RegExp(`${num} Pa(?![\\w ]s\\b|\\w)`, "g"),
             (_, v) => `${fmt(fromSI(Number(v), "pressure"), 4)} ${getPressureUnit()}`);
}

// Put each server message next to the field it concerns (by its location, or the `field` it names).
function showErrors(formId, prefix, err, fallback) {
  const fields = [...$(formId).querySelectorAll("input, select")].map((el) => el.name);
  let placed = false;
  for (const d of err.detail || []) {
    // the library's messages start with the `argument` they concern; then the location path
    const names = [...[...String(d.msg).matchAll(/`([a-zA-Z_]+)`/g)].map((m) => m[1]),
                   ...(d.loc || []).map(String).reverse()];
    const field = names.find((n) => fields.includes(n));
    if (field) {
      const el = $(`${prefix}-${field}`);
      $(`err-${prefix}-${field}`).textContent = inUserUnits(d.msg.replace(/^Value error, /, ""));
      el.setAttribute("aria-invalid", "true");
      placed = true;
    }
  }
  if (!placed && fallback) fallback.textContent = inUserUnits(err.message);
}

function status(text) { $("status").textContent = text; }

// --- stale results --------------------------------------------------------------------------
// A result whose inputs changed and could not be recomputed (an invalid input, an infeasible
// request) is greyed with the reason on it until it is recomputed.

function staleBoxes(panel) {
  return [...$(`panel-${panel}`).querySelectorAll("figure, .result, .check")];
}

function markStale(panel, reason, boxes = staleBoxes(panel)) {
  for (const box of boxes) {
    box.classList.add("stale-box", "stale");
    let r = box.querySelector(":scope > .stale-reason");
    if (!r) {
      r = document.createElement("p");
      r.className = "stale-reason";
      r.setAttribute("role", "status");
      box.prepend(r);
    }
    r.textContent = `Out of date: ${reason}`;
  }
}

function clearStale(panel, boxes = staleBoxes(panel)) {
  for (const box of boxes) box.classList.remove("stale");
}

// --- URL state ------------------------------------------------------------------------------

function saveUrl() {
  const s = JSON.stringify(state);
  history.replaceState(null, "", `#${encodeURIComponent(s)}`);
}

function loadUrl() {
  if (!location.hash || location.hash.length < 3) return false;
  try {
    Object.assign(state, JSON.parse(decodeURIComponent(location.hash.slice(1))));
    return true;
  } catch {
    status("The link could not be read; starting from the defaults.");
    return false;
  }
}

// --- stage 1: rapid design ------------------------------------------------------------------

function rapidBody() {
  const v = readForm("rapid-form");
  return { tensile_force: v.tensile_force ?? 0, stroke: v.stroke, compressive_force: v.compressive_force ?? 0,
           compression_mode: v.compression_mode, supply_pressure: v.supply_pressure,
           max_outer_diameter: v.max_outer_diameter, max_length: v.max_length,
           max_reduced_length: v.max_reduced_length, criterion: v.criterion,
           safety_factor: v.safety_factor ?? 1, response_time: v.response_time };
}

const MARGIN_LABELS = {
  tensile_force: "tensile force", compressive_force: "compressive force", outer_diameter: "outer diameter",
  length: "length", axis_clearance: "central membrane clear of the axis", half_circle: "φ ≤ π/2 over the stroke",
};

function showPoint(p) {
  const g = p.geometry;
  const rows = [
    ["connection radius r", `${fmt(p.r * 1e3)} mm`], ["fibre length L_f", `${fmt(p.L_f * 1e3)} mm`],
    ["slimness δ", fmt(p.delta, 3)], ["working length", `${fmt(p.L_min * 1e3)} – ${fmt(p.L_max * 1e3)} mm`],
    ["starting geometry r_e, r_i, r_c", `${fmt(g.r_e * 1e3)}, ${fmt(g.r_i * 1e3)}, ${fmt(g.r_c * 1e3)} mm`],
    ["outer diameter", `${fmt(p.outer_diameter * 1e3)} mm`],
    ["smallest tensile force (ideal / simplified)", `${fmt(p.tensile_force)} N / ${fmt(p.simplified_tensile_force)} N`],
    ["smallest compressive force (ideal / simplified)",
     `${fmt(p.compressive_force)} N / ${fmt(p.simplified_compressive_force)} N`],
  ];
  for (const [k, m] of Object.entries(p.margins)) {
    rows.push([`margin: ${MARGIN_LABELS[k] || k}`, `${m >= 0 ? "met" : "NOT met"}, ${(m * 100).toFixed(1)} %`]);
  }
  $("rapid-point").innerHTML = "";
  const table = document.createElement("table");
  table.className = "table";
  table.id = "rapid-margins";
  for (const [k, v] of rows) {
    const tr = table.insertRow();
    tr.insertCell().textContent = k;
    tr.insertCell().textContent = v;
  }
  $("rapid-point").appendChild(table);
}

let rapidOut = null;
let shownPoint = null;  // the point the stage 1 table shows: the recommendation or the chosen one
async function updateRapid() {
  clearErrors("rapid-form");
  $("rapid-message").textContent = "";
  state.rapid = readForm("rapid-form");
  saveUrl();
  try {
    rapidOut = await api.post("api/v1/rapid/size", { ...rapidBody(), n_grid: 81 });
  } catch (err) {
    showErrors("rapid-form", "rapid", err, $("rapid-message"));
    renderCheck("rapid", null, "Not checked: the requirements above are not valid.");
    shownPoint = null;
    markStale("rapid", `not recomputed (${inUserUnits(err.message)})`);
    return;
  }
  clearStale("rapid");
  $("rapid-message").textContent = rapidOut.message;
  let point = rapidOut.recommendation;
  if (state.chosen) {
    try {
      const ev = await api.post("api/v1/rapid/evaluate", { requirements: rapidBody(), ...state.chosen });
      point = ev.point;
      rapidOut.curves = ev.curves;
    } catch (err) {
      state.chosen = null;
      $("rapid-message").textContent += ` (the chosen point was dropped: ${err.message})`;
    }
  }
  if (point) {
    showPoint(point);
    writeForm("choose-form", { r: point.r, L_f: point.L_f });
    let check = rapidOut.check;
    if (state.chosen) {
      try { check = await api.post("api/v1/detailed/check", { geometry: point.geometry, requirements: rapidBody() }); }
      catch (err) { check = null; $("rapid-check-verdict").textContent = inUserUnits(err.message); }
    }
    if (check) renderCheck("rapid", check);
  } else {
    $("rapid-point").innerHTML = "";
    renderCheck("rapid", null, "No point to check: nothing meets the requirements.");
  }
  shownPoint = point;
  await plots.rapidRegion("plot-rapid-region", rapidOut, state.chosen);
  await plots.figure10("plot-rapid-curves", rapidOut.curves);
  if (!point) {  // nothing feasible: figure 10's first curve is no design's
    markStale("rapid", "nothing meets the requirements; the curves are the paper's family around the searched "
              + "slimness, not a design", [$("plot-rapid-curves").closest("figure")]);
  }
  timing.lastRender.rapid = performance.now();
  bindRegionClick();
  if (document.body.dataset.ready) {  // the requirements changed: stages 2 and 3 check against them
    const a = actuator();
    await Promise.all([updateCheck("detailed", { model: "ideal" }),
                       updateCheck("identified", { model: "identified", identified: a.identified, supply: a.supply })]);
  }
}

function bindRegionClick() {
  const el = $("plot-rapid-region");
  if (el.dataset.bound) return;
  el.dataset.bound = "1";
  el.on("plotly_click", (ev) => {
    const pt = ev.points[0];
    state.chosen = { r: pt.x / 1e3, L_f: pt.y / 1e3 };
    updateRapid();
  });
}

// --- the requirements' check (stages 1, 2, 3) -------------------------------------------------

const CRITERION_LABELS = {
  tensile_force: "smallest tensile force over the stroke", compressive_force: "smallest push over the stroke",
  outer_diameter: "outer diameter", length: "length L_max", response_time: "longest t99 (tension, compression)",
  valid_over_stroke: "points of the stroke the model flags", stroke: "stroke",
};

/** A criterion's value in the units on screen. */
function criterionValue(v, unit) {
  if (v === null || v === undefined) return "not reached";
  if (unit === "m") return `${fmt(v * 1e3, 4)} mm`;
  if (unit === "s") return `${fmt(v * 1e3, 4)} ms`;
  if (unit === "N") return `${fmt(v, 4)} N`;
  return fmt(v, 4);
}

/** The check table of a stage (`prefix`: rapid, detailed, identified), with the failing criteria
 * named in its verdict; `reason` instead when there is nothing to check. */
function renderCheck(prefix, check, reason) {
  const table = $(`${prefix}-check`);
  const verdict = $(`${prefix}-check-verdict`);
  table.innerHTML = "";
  $(`${prefix}-check-box`).dataset.pass = check ? String(check.pass) : "";
  if (!check) { verdict.textContent = reason || ""; return; }
  const head = table.createTHead().insertRow();
  for (const h of ["criterion", "required", "achieved", "margin", "decided at L", "result"]) {
    const th = document.createElement("th"); th.textContent = h; head.appendChild(th);
  }
  const body = table.createTBody();
  for (const c of check.criteria) {
    const tr = body.insertRow();
    tr.dataset.criterion = c.name;
    tr.className = c.passed ? "pass" : "fail";
    const required = c.name === "valid_over_stroke" ? "none" : `${c.name === "outer_diameter" || c.name === "length"
      || c.name === "response_time" ? "≤ " : "≥ "}${criterionValue(c.required, c.unit)}`;
    for (const v of [CRITERION_LABELS[c.name] || c.name, required, criterionValue(c.achieved, c.unit),
                     `${(c.margin * 100).toFixed(1)} %`, c.at_L === null ? "–" : `${fmt(c.at_L * 1e3, 4)} mm`,
                     c.passed ? "pass" : "FAIL"]) tr.insertCell().textContent = v;
  }
  const failed = check.criteria.filter((c) => !c.passed);
  verdict.textContent = check.pass ? "Passes every requirement over the working stroke."
    : `Fails: ${failed.map((c) => `${CRITERION_LABELS[c.name] || c.name} (${criterionValue(c.achieved, c.unit)}, `
      + `required ${criterionValue(c.required, c.unit)}${c.at_L === null ? "" : ` at L = ${fmt(c.at_L * 1e3, 4)} mm`})`)
      .join("; ")}.`;
  if (check.notes && check.notes.length) verdict.textContent += ` ${check.notes.map(inUserUnits).join(" ")}`;
}

/** Check the current geometry against the stage 1 requirements (stage 2: ideal, stage 3: identified). */
async function updateCheck(prefix, extra) {
  let requirements;
  try { requirements = rapidBody(); } catch { requirements = null; }
  try {
    renderCheck(prefix, await api.post("api/v1/detailed/check", { geometry: detailedBody().geometry, requirements,
                                                                     ...extra }));
  } catch (err) {
    renderCheck(prefix, null, `Not checked: ${inUserUnits(err.message)} (the requirements are set at stage 1).`);
  }
}

// --- stage 2: detailed design ---------------------------------------------------------------

function detailedBody(values = readForm("detailed-form")) {
  const { pressures, ...geometry } = values;
  return { geometry, pressures };
}

/** The load simulation's initial length follows the geometry (0.88 of the shorter fibre length)
 * until the user sets it, and whenever it no longer lies below the fibre length. */
function syncLoadDefaults() {
  const g = state.detailed || {};
  const Lf = Math.min(g.L_fe, g.L_fc);
  if (!(Lf > 0)) return;
  const v = readForm("load-form");
  if (state.loadL0Auto !== false || !(v.L0 < Lf)) {
    writeForm("load-form", { L0: Math.round(0.88 * Lf * 1e4) / 1e4 });
    state.loadL0Auto = true;
    state.load = readForm("load-form");
  }
}

async function updateDetailed() {
  clearErrors("detailed-form");
  $("detailed-summary").textContent = "";
  state.detailed = readForm("detailed-form");
  syncLoadDefaults();
  saveUrl();
  let out;
  try {
    out = await api.post("api/v1/detailed/characteristics", detailedBody());
  } catch (err) {
    showErrors("detailed-form", "detailed", err, $("detailed-summary"));
    markStale("detailed", `not recomputed (${inUserUnits(err.message)})`,
              staleBoxes("detailed").filter((b) => b.id !== "detailed-summary"));
    return;
  }
  clearStale("detailed");
  $("detailed-summary").innerHTML = "";
  const t = document.createElement("table");
  t.className = "table";
  t.id = "detailed-table";
  for (const [k, v] of [
    ["tensile stroke (ideal model)", `${fmt(out.stroke * 1e3)} mm`],
    ["tensile stroke (rapid estimate)", `${fmt(out.rapid_stroke * 1e3)} mm`],
    ["stroke lost to Δr = r_e − r_c", `${fmt(out.stroke_loss * 1e3)} mm`],
    ["working range (the tensile stroke, up to 0.95 L_f)",
     `L = ${fmt(out.force_range.L_min * 1e3, 4)}–${fmt(out.force_range.L_max * 1e3, 4)} mm`],
    ["largest tensile force in it", forceAt(out.force_range.max_tensile, out.force_range.at_tensile)],
    ["largest compressive force in it", forceAt(out.force_range.max_compressive, out.force_range.at_compressive)],
  ]) { const tr = t.insertRow(); tr.insertCell().textContent = k; tr.insertCell().textContent = v; }
  $("detailed-summary").appendChild(t);
  const ul = $("detailed-warnings");
  ul.innerHTML = "";
  const byCode = {};
  for (const [mode, list] of Object.entries(out.curves)) {
    for (const c of list) {
      for (const w of c.warnings) {
        const entry = byCode[w.code] || (byCode[w.code] = { message: w.message, where: [] });
        entry.where.push(`${plots.modeLabel(mode)} at ${fmt(fromSI(c.pressure, "pressure"), 3)} ${getPressureUnit()}, `
          + `${w.count} of ${c.L.length} points, ${warningRanges(w)}`);
      }
    }
  }
  for (const [code, e] of Object.entries(byCode)) {
    const li = document.createElement("li");
    li.textContent = `⚠ ${code}: ${e.message}. Concerns: ${e.where.join("; ")}.`;
    ul.appendChild(li);
  }
  const overlays = [];
  for (const o of state.overlays) {
    try {
      const d = await api.get(`api/v1/designs/${o.id}`);
      if (d.content.detailed) overlays.push({ name: d.name, out: await api.post("api/v1/detailed/characteristics", d.content.detailed) });
    } catch { /* a deleted design simply drops out of the overlay */ }
  }
  await updateCheck("detailed", { model: "ideal" });
  await plots.detailedCurves("plot-detailed-curves", out, overlays);
  await plots.detailedLoss("plot-detailed-loss", out);
  await plots.bifac2("plot-detailed-bifac2", out);
  timing.lastRender.detailed = performance.now();
}

// --- stage 3: identified evaluation ---------------------------------------------------------

const SUPPLY_FIELDS = ["conductance_c", "conductance_i", "conductance_e", "critical_pressure_ratio", "subsonic_index",
                       "polytropic_index", "dead_volume_c", "dead_volume_i", "dead_volume_e"];

function actuator() {
  const v = readForm("identified-form");
  const g = detailedBody().geometry;
  const out = { preset: "prototype", geometry: g, identified: { k: v.k, c_m: v.c_m, c_e: v.c_e, c_c: v.c_c },
                supply: Object.fromEntries(SUPPLY_FIELDS.map((n) => [n, v[n]])), effects: state.effects };
  if (state.supplyModel) {  // from the supply loop: the ports it fitted and the supply effects it found
    out.supply = state.supplyModel.supply;
    out.supply_effects = state.supplyModel.supply_effects;
  }
  return out;
}

/** Stage 3's characteristic and step figures and its check (the load simulation has its own button). */
function staleIdentified() {
  return staleBoxes("identified").filter((b) => !b.querySelector("#plot-identified-load"));
}

let identifiedGeometry = null;  // the geometry stage 3 last ran on: a changed one reruns it when its tab opens

let identifiedRun = 0;  // the latest updateIdentified: an older one still waiting on the server gives way to it

async function updateIdentified() {
  const run = ++identifiedRun;
  identifiedGeometry = JSON.stringify(detailedBody().geometry);
  clearErrors("identified-form");
  state.identified = readForm("identified-form");
  saveUrl();
  const notes = [];
  if (state.effects.length) notes.push(`Augmented model: ${state.effects.map((e) => e.name).join(", ")} (from the measured-data loop).`);
  if (state.supplyModel) {
    const names = state.supplyModel.supply_effects.map((e) => e.name);
    notes.push(`Supply side from the supply loop: fitted port conductances${names.length ? `, ${names.join(", ")}` : ""}.`);
  }
  $("identified-effects").textContent = notes.join(" ");
  const v = state.identified;
  try {
    const { supply_effects: _dynamicOnly, ...statics } = actuator();  // the characteristics are static
    const curves = await api.post("api/v1/identified/characteristics", { ...statics, pressures: v.pressures });
    if (run !== identifiedRun) return;
    await plots.identifiedCurves("plot-identified-curves", curves);
    const L = v.step_x * Math.min(actuator().geometry.L_fe, actuator().geometry.L_fc);
    const modes = ["tension", "compression_a", "compression_b"];
    const answers = await Promise.all(modes.map((mode) => api.post("api/v1/identified/step", {
      ...actuator(), mode, supply_pressure: v.step_pressure, L, n_samples: 601 })));
    const responses = Object.fromEntries(modes.map((m, k) => [m, answers[k]]));  // always in the modes' order
    const a = actuator();
    await updateCheck("identified", { model: "identified", identified: a.identified, supply: a.supply });
    if (run !== identifiedRun) return;
    await plots.stepResponses("plot-identified-step", responses);
    const t = $("identified-t99");
    t.innerHTML = "<tr><th>mode</th><th>t99 [ms]</th><th>final force [N]</th></tr>";
    for (const [mode, r] of Object.entries(responses)) {
      const tr = t.insertRow();
      tr.insertCell().textContent = plots.modeLabel(mode);
      tr.insertCell().textContent = fmt(r.t99 * 1e3, 3);
      tr.insertCell().textContent = fmt(r.F_final, 4);
    }
    const ul = $("identified-step-warnings");
    ul.innerHTML = "";
    for (const [mode, r] of Object.entries(responses)) listWarnings(ul, r.warnings || [], `${plots.modeLabel(mode)}: `);
    timing.lastRender.identified = performance.now();
    clearStale("identified", staleIdentified());
  } catch (err) {
    showErrors("identified-form", "identified", err, $("identified-effects"));
    markStale("identified", `not recomputed (${inUserUnits(err.message)})`, staleIdentified());
  }
}

/** A headline force with where it is reached, in the units on screen. */
function forceAt(F, at) {
  if (!at) return "none";
  return `${fmt(F, 4)} N (${plots.modeLabel(at.mode)}, ${fmt(fromSI(at.pressure, "pressure"), 3)} ${getPressureUnit()}, `
    + `L = ${fmt(at.L * 1e3, 4)} mm)`;
}

/** Every stretch a warning concerns, in the units on screen: L in mm, t in ms. */
function warningRanges(w) {
  const unit = { L: ["L", 1e3, "mm"], t: ["t", 1e3, "ms"] }[w.axis];
  if (!unit || !w.ranges || !w.ranges.length) return `${w.count} points`;
  const [name, k, u] = unit;
  return `${name} = ` + w.ranges.map(([a, b]) => (a === b ? `${fmt(a * k, 4)}` : `${fmt(a * k, 4)}–${fmt(b * k, 4)}`))
    .join(", ") + ` ${u}`;
}

function listWarnings(ul, warnings, prefix = "") {
  for (const w of warnings) {
    const li = document.createElement("li");
    li.textContent = `⚠ ${prefix}${w.code} (${warningRanges(w)}): ${w.message}`;
    ul.appendChild(li);
  }
}

async function runLoad() {
  clearErrors("load-form");
  state.load = readForm("load-form");
  saveUrl();
  const v = state.load;
  const ports = { tension: ["i", "e"], compression_a: ["c", "i"], compression_b: ["c", "i", "e"] }[v.mode];
  const supply_pressures = Object.fromEntries(ports.map((p) => [p, { type: "step", final: v.pressure, time: 0.01 }]));
  try {
    const sim = await api.post("api/v1/identified/simulate", {
      ...actuator(), load: { mass: v.mass, stiffness: v.stiffness, damping: v.damping,
                             external_force: { type: "constant", value: v.force } },
      supply_pressures, duration: v.duration, L0: v.L0, n_samples: 601 });
    await plots.loadSimulation("plot-identified-load", sim);
    const ul = $("load-warnings");
    ul.innerHTML = "";
    listWarnings(ul, sim.warnings);
  } catch (err) {
    showErrors("load-form", "load", err, $("load-warnings"));
  }
}

// --- measured data --------------------------------------------------------------------------

const datasetKinds = {};
async function refreshDatasets() {
  const sel = $("dataset-select");
  const list = await api.getAll("api/v1/datasets");
  sel.innerHTML = '<option value="">(none)</option>';
  for (const d of list) {
    datasetKinds[d.id] = d.kind;
    const o = document.createElement("option");
    o.value = d.id;
    o.textContent = d.kind === "transient" ? `${d.name} (${d.n_runs} recorded transients)`
      : `${d.name} (${d.n_samples} samples)`;
    sel.appendChild(o);
  }
  sel.value = state.datasetId || "";
}

async function uploadFile(file) {
  $("data-error").textContent = "";
  const text = await file.text();
  try {
    const d = await api.postText(`api/v1/datasets?name=${encodeURIComponent(file.name)}`, text);
    state.datasetId = d.id;
    await refreshDatasets();
    status(d.kind === "transient" ? `Stored ${d.name}: ${d.n_runs} recorded transients, ${d.n_samples} samples.`
      : `Stored ${d.name}: ${d.n_samples} samples, ${d.sweeps} sweeps.`);
    await runLoop();
  } catch (err) {
    $("data-error").textContent = `${file.name}: ${err.message}`;
  }
}

let lastReport = null;
/** Follow a job (a loop, a supply loop, a study) until it ends: its progress bar `${prefix}-progress` and
 * message `${prefix}-message` every `interval` ms; a failure's reason into `errorBox`. The ended job. */
async function followJob(job, path, prefix, errorBox, interval, percent = true) {
  $(`${prefix}-job`).hidden = false;
  while (job.status === "queued" || job.status === "running") {
    $(`${prefix}-progress`).value = job.progress;
    $(`${prefix}-message`).textContent = percent ? `${Math.round(100 * job.progress)} %: ${job.message}` : job.message;
    await new Promise((ok) => setTimeout(ok, interval));
    job = await api.get(`${path}/${job.id}`);
  }
  $(`${prefix}-progress`).value = job.progress;
  $(`${prefix}-message`).textContent = job.status === "done" ? "done" : `${job.status}: ${job.message}`;
  if (job.status === "failed") errorBox.textContent = job.error ? job.error.msg : job.message;
  return job;
}

/** Ask a running job to stop; its message says so. */
async function cancelJob(path, id, prefix, errorBox) {
  if (!id) return;
  try { await api.del(`${path}/${id}`); $(`${prefix}-message`).textContent = "cancelling…"; }
  catch (err) { errorBox.textContent = err.message; }
}

async function runLoop() {
  $("data-error").textContent = "";
  state.datasetId = $("dataset-select").value;
  saveUrl();
  if (!state.datasetId) { $("data-error").textContent = "Choose a CSV file or a stored dataset first."; return; }
  if (datasetKinds[state.datasetId] === "transient") { await runSupplyLoop(); return; }
  $("run-loop").disabled = true;
  $("loop-report").innerHTML = "";
  try {
    // a job: followed every half second with its progress bar, cancellable
    let job = await api.post("api/v1/loops", { geometry: detailedBody().geometry, dataset_id: state.datasetId });
    loopJob = job.id;
    job = await followJob(job, "api/v1/loops", "loop", $("data-error"), 500);
    if (job.status === "done") {
      lastReport = window.bifac3.lastLoopReport = job.report;
      showReport(lastReport);
      offerLoopToStudies(lastReport);
    }
  } catch (err) {
    $("data-error").textContent = err.message;
  } finally {
    loopJob = null;
    $("run-loop").disabled = false;
  }
}

// --- studies: tolerance, sensitivity, Pareto front, valve sizing of the current design ---------

const OBJECTIVES = {
  outer_diameter: "outer diameter (smallest)", length: "length L_max (shortest)", t99: "t99 (fastest)",
  tensile_force: "smallest tension force (largest)", compressive_force: "smallest push (largest)",
  air_per_cycle: "free air per cycle (least)",
};
const MODE_NAMES = ["tension", "compression_a", "compression_b"];
let openedDesign = null;  // {id, name} of the design last opened or saved: a study can be stored with it

function showStudyKind() {
  const kind = $("study-kind").value;
  for (const el of $("study-form").querySelectorAll("[data-kinds]")) {
    el.hidden = !el.dataset.kinds.split(" ").includes(kind);
  }
}

/** The tolerance study may draw the identified parameters from the last loop's fit: offer it, with the
 * fitted k and its standard error. */
function offerLoopToStudies(report) {
  $("study-use_loop").disabled = !report;
  const f = report && report.final;
  $("study-loop-name").textContent = f ? `(k = ${fmt(f.params.k / 1e3, 4)} ± ${fmt(f.stderr.k / 1e3, 2)} N/mm)`
    : "(run the loop in Measured data first)";
}

function setOpenedDesign(d) {
  openedDesign = d ? { id: d.id, name: d.name } : null;
  $("study-store").disabled = !openedDesign;
  if (!openedDesign) $("study-store").checked = false;
  $("study-store-name").textContent = openedDesign ? `“${openedDesign.name}”` : "(open or save a design first)";
}

/** The identified parameters of a loop report's final fit and their covariance, for the tolerance
 * study: cov_ij = rho_ij se_i se_j from its correlation matrix and standard errors (SI). */
function loopCovariance(report) {
  if (!report) return null;
  const fit = report.final, names = ["k", "c_m", "c_e", "c_c"].filter((n) => n in fit.stderr);
  const at = names.map((n) => fit.correlation.names.indexOf(n));
  const matrix = names.map((a, i) => names.map((b, j) => {
    const rho = i === j ? 1 : fit.correlation.matrix[at[i]][at[j]];
    return rho * fit.stderr[a] * fit.stderr[b];
  }));
  return { identified: Object.fromEntries(names.map((n) => [n, fit.params[n]])), covariance: { names, matrix } };
}

/** The body of the study chosen in the Studies tab, from its form and the current design. */
function studyBody() {
  const v = readForm("study-form");
  const a = actuator();
  const L = v.x * Math.min(a.geometry.L_fe, a.geometry.L_fc);
  const base = { kind: v.kind, preset: a.preset, geometry: a.geometry, identified: a.identified, supply: a.supply };
  if ($("study-store").checked && openedDesign) base.design_id = openedDesign.id;
  const point = (mode) => ({ mode, L, supply_pressure: v.pressure });
  if (v.kind === "tolerance") {
    const tol = { r_e: v.tol_r, r_i: v.tol_r, r_c: v.tol_r, L_fe: v.tol_L, L_fc: v.tol_L, c_e: v.tol_angle,
                  c_c: v.tol_angle, k: (v.tol_k / 100) * a.identified.k };
    // stage 1's requirements at each mode's point: the force (with the safety factor) and the response time
    const req = rapidBody();
    const need = { tension: req.tensile_force, [req.compression_mode]: req.compressive_force };
    const points = MODE_NAMES.map((mode) => {
      const p = point(mode);
      if (need[mode] > 0) p.force_at_least = need[mode] * req.safety_factor;
      if (req.response_time && mode in need) p.t99_at_most = req.response_time;
      return p;
    });
    const fit = $("study-use_loop").checked ? loopCovariance(lastReport) : null;
    if (fit) {
      for (const n of fit.covariance.names) delete tol[n];
      return { ...base, identified: { ...a.identified, ...fit.identified }, samples: v.samples, tolerances: tol,
               points, covariance: fit.covariance };
    }
    return { ...base, samples: v.samples, tolerances: tol, points };
  }
  if (v.kind === "sensitivity") {
    const g = a.geometry, k = a.identified;
    const half = { r_e: v.sens_r, r_i: v.sens_r, r_c: v.sens_r, L_fe: v.sens_L, L_fc: v.sens_L, c_e: v.sens_angle,
                   c_c: v.sens_angle, k: (v.sens_k / 100) * k.k };
    const nominal = { ...g, k: k.k, c_e: k.c_e, c_c: k.c_c };
    const bounds = Object.fromEntries(Object.entries(half).filter(([, h]) => h > 0)
      .map(([n, h]) => [n, [nominal[n] - h, nominal[n] + h]]));
    return { ...base, method: v.method, samples: v.sens_samples, bounds, points: [point(v.sens_mode)] };
  }
  if (v.kind === "pareto") {
    return { ...base, requirements: rapidBody(), objectives: [v.obj_x, v.obj_y], population: v.population,
             generations: v.generations };
  }
  const targets = Object.fromEntries(MODE_NAMES.filter((m) => v[`target_${m}`] > 0)
    .map((m) => [m, v[`target_${m}`] / 1e3]));
  return { ...base, targets, L, supply_pressure: v.pressure };
}

/** The API's error on the study's body, its fields named as the form's (the sensitivity's samples, a
 * point's L and pressure, the objectives, the targets), so that each message lands next to its field. */
function studyErrorsOnForm(err) {
  const kind = $("study-kind").value;
  const quantities = (p) => ({ r_e: `${p}_r`, r_i: `${p}_r`, r_c: `${p}_r`, L_fe: `${p}_L`, L_fc: `${p}_L`,
                                c_e: `${p}_angle`, c_c: `${p}_angle`, k: `${p}_k` });
  const rename = { L: "x", supply_pressure: "pressure", objectives: "obj_y",
                   ...(kind === "tolerance" ? quantities("tol") : {}),
                   ...(kind === "sensitivity" ? { samples: "sens_samples", mode: "sens_mode", ...quantities("sens") }
                     : {}),
                   ...(kind === "valves" ? { targets: `target_${MODE_NAMES.find((m) => $(`study-target_${m}`).value)
                                                      || "tension"}` } : {}) };
  const field = (name) => rename[name] || name;
  const detail = (err.detail || []).map((d) => ({
    ...d, loc: (d.loc || []).map((x) => field(String(x))),
    msg: String(d.msg).replace(/`([a-zA-Z_.0-9]+)`/g, (_, n) => `\`${field(n.split(".").pop())}\``),
  }));
  return Object.assign(new Error(err.message), { detail });
}

let studyJob = null;
async function runStudy() {
  $("study-error").textContent = "";
  clearErrors("study-form");
  $("run-study").disabled = true;
  try {
    const body = studyBody();
    window.bifac3.lastStudyBody = body;
    let job = await api.post("api/v1/studies", body);
    studyJob = job.id;
    job = await followJob(job, "api/v1/studies", "study", $("study-error"), 300);
    if (job.status === "done") showStudy(job.result);
  } catch (err) {
    showErrors("study-form", "study", studyErrorsOnForm(err), $("study-error"));
  } finally {
    studyJob = null;
    $("run-study").disabled = false;
  }
}

async function cancelStudy() { await cancelJob("api/v1/studies", studyJob, "study", $("study-error")); }

/** Fill the study table: a header row and one row of cells (text, or an element) per entry. */
function studyTable(header, rows) {
  const table = $("study-table");
  table.innerHTML = "";
  const head = table.createTHead().insertRow();
  for (const h of header) {
    const th = document.createElement("th");
    th.textContent = h;
    head.appendChild(th);
  }
  const body = table.createTBody();
  for (const cells of rows) {
    const row = body.insertRow();
    for (const c of cells) {
      const td = row.insertCell();
      if (c instanceof Node) td.appendChild(c); else td.textContent = c;
    }
  }
}

const num = (v, scale = 1, digits = 1) => (v === null || v === undefined ? "–" : (v * scale).toFixed(digits));

/** Open a design of a Pareto front: its geometry in stage 2, its conductance on every port in stage 3. */
async function openParetoDesign(d, index) {
  writeForm("detailed-form", { r_e: d.r_e, r_i: d.r_i, r_c: d.r_c, L_fe: d.L_fe, L_fc: d.L_fc });
  writeForm("identified-form", { conductance_c: d.C, conductance_i: d.C, conductance_e: d.C });
  state.detailed = readForm("detailed-form");
  state.identified = readForm("identified-form");
  status(`Opened design ${index} of the Pareto front: its geometry in stage 2, its port conductance in stage 3.`);
  await updateAll();
}

function showStudy(result) {
  const captions = {
    tolerance: "Median with the 5-95 % range, and the mean, over the drawn actuators.",
    sensitivity: result.method === "sobol"
      ? "Total (ST) and first-order (S1) Sobol indices with their 95 % intervals, largest at the top."
      : "Morris's mu* (mean absolute elementary effect, in the output's unit) with its 95 % interval, and sigma.",
    pareto: "Each point a design that meets the requirements and no other design beats on both objectives; click "
            + "a point to open it.",
    valves: "t99 against the conductance of the ports each mode fills; dotted: the targets; stars: the sized valves.",
  };
  const where = result.engine === "dask" ? "the Dask cluster" : "this server";
  const notes = [...(result.notes || []), ...(result.points || []).flatMap((p) => p.notes.map(
    (n) => `${plots.modeLabel(p.mode)}: ${n}`))];
  $("study-summary").textContent = `${result.stored ? `${result.stored}. ` : ""}Ran on ${where}, `
    + `${result.workers} workers.`;
  $("study-notes").replaceChildren(...notes.map((n) => {
    const li = document.createElement("li");
    li.textContent = inUserUnits(n);
    return li;
  }));
  if (result.kind === "tolerance") {
    studyTable(["Mode", "Valid", "Force p05 [N]", "p50 [N]", "p95 [N]", "mean [N]", "std [N]", "t99 p05 [ms]",
                "p50 [ms]", "p95 [ms]", "Stroke p05 [mm]", "p50 [mm]", "p95 [mm]", "Meets stage 1 [%]"],
               result.points.map((p) => [plots.modeLabel(p.mode), String(p.valid),
                                         ...["p05", "p50", "p95", "mean", "std"].map((k) => num(p.force[k])),
                                         ...["p05", "p50", "p95"].map((k) => num(p.t99[k], 1e3, 2)),
                                         ...["p05", "p50", "p95"].map((k) => num(p.stroke[k], 1e3, 2)),
                                         p.p_meets === null ? "–" : num(p.p_meets, 100, 1)]));
  } else if (result.kind === "sensitivity") {
    const sobol = result.method === "sobol";
    const rows = [];
    for (const o of result.outputs) {
      for (const [name, v] of Object.entries(o.indices)) {
        rows.push(sobol ? [o.output, name, `${num(v.S1, 1, 3)} ± ${num(v.S1_conf, 1, 3)}`,
                           `${num(v.ST, 1, 3)} ± ${num(v.ST_conf, 1, 3)}`]
          : [o.output, name, `${fmt(v.mu_star, 4)} ± ${fmt(v.mu_star_conf, 2)} ${o.unit}`, `${fmt(v.sigma, 4)} ${o.unit}`]);
      }
    }
    studyTable(["Output", "Input", sobol ? "S1" : "mu*", sobol ? "ST" : "sigma"], rows);
  } else if (result.kind === "pareto") {
    studyTable(["", "r_e [mm]", "r_i [mm]", "r_c [mm]", "L_f [mm]", "C [dm^3/(s bar)]", "D [mm]", "L_max [mm]",
                "F_t min [N]", "F_c min [N]", "t99 [ms]", "air [l]"],
               result.designs.map((d, i) => {
                 const open = document.createElement("button");
                 open.type = "button";
                 open.textContent = `Open ${i}`;
                 open.addEventListener("click", () => openParetoDesign(d, i));
                 return [open, num(d.r_e, 1e3, 2), num(d.r_i, 1e3, 2), num(d.r_c, 1e3, 2), num(d.L_fe, 1e3, 2),
                         num(d.C, 1e8, 3), num(d.outer_diameter, 1e3), num(d.length, 1e3), num(d.tensile_force, 1, 0),
                         num(d.compressive_force, 1, 0), num(d.t99, 1e3, 2), num(d.air_per_cycle, 1e3, 3)];
               }));
  } else {
    studyTable(["Mode", "Target [ms]", "Now [ms]", "Factor", "Ports: C [dm^3/(s bar)]", "Ideal orifice [mm]",
                "t99 sized [ms]"],
               result.modes.map((m) => [plots.modeLabel(m.mode), num(m.target, 1e3, 1), num(m.t99_present, 1e3, 1),
                                        m.factor === null ? m.note : m.factor.toFixed(3),
                                        m.conductances ? m.ports.map((p) => `${p} ${num(m.conductances[p], 1e8, 3)}`)
                                          .join(", ") : "–",
                                        m.diameters ? m.ports.map((p) => `${p} ${num(m.diameters[p], 1e3, 2)}`)
                                          .join(", ") : "–",
                                        num(m.t99_check, 1e3, 2)]));
  }
  $("study-caption").textContent = captions[result.kind];
  $("study-plots").hidden = false;
  const figure = result.figures[{ tolerance: "tolerance", sensitivity: "sensitivity", pareto: "pareto",
                                  valves: "valves" }[result.kind]];
  // a figure that sets its own height (one tornado per output) gets it; the others the plot's
  $("plot-study").style.height = figure.layout && figure.layout.height ? `${figure.layout.height}px` : "";
  window.Plotly.purge($("plot-study"));  // a figure of another kind keeps nothing of the last one's layout
  plots.showFigure("plot-study", figure).then((div) => {
    div.removeAllListeners?.("plotly_click");
    if (result.kind === "pareto") {
      div.on("plotly_click", (ev) => {
        const i = ev.points[0].customdata;
        openParetoDesign(result.designs[i], i);
      });
    }
  });
  window.bifac3.lastStudy = result;
}

let loopJob = null;
async function cancelLoop() { await cancelJob("api/v1/loops", loopJob, "loop", $("data-error")); }

function showReport(rep) {
  const box = $("loop-report");
  box.innerHTML = "";
  const p = document.createElement("p");
  p.className = "conclusion";
  p.textContent = rep.conclusion;
  box.appendChild(p);
  const t = document.createElement("table");
  t.className = "table";
  t.id = "loop-metrics";
  t.innerHTML = "<tr><th>data</th><th>model</th><th>RMSE [N]</th><th>RMSE without outliers [N]</th>"
    + "<th>robust scale [N]</th><th>MAE [N]</th><th>max [N]</th><th>RMSE [% of range]</th></tr>";
  for (const [label, key] of [["training", "train"], ["held-out", "heldout"]]) {
    for (const when of ["before", "after"]) {
      const m = rep[key][when];
      const tr = t.insertRow();
      for (const v of [label, when === "before" ? "baseline" : "final", fmt(m.rmse, 3), fmt(m.rmse_inliers, 3),
                       fmt(m.robust_scale, 3), fmt(m.mae, 3), fmt(m.max_error, 3), fmt(m.rmse_percent, 3)])
        tr.insertCell().textContent = v;
    }
  }
  box.appendChild(t);
  const o = document.createElement("p");
  o.id = "loop-outliers";
  o.textContent = rep.outliers.count
    ? `${rep.outliers.count} samples flagged as outliers (standing out from their neighbours in the sweep by more `
      + `than ${fmt(rep.outliers.threshold, 2)} noise standard deviations) and left out of the fits: `
      + `${rep.outliers.train_indices.length} training, `
      + `${rep.outliers.heldout_indices.length} held-out (indices in the JSON report; plot below).`
    : "No outliers.";
  box.appendChild(o);
  const h = document.createElement("h3");
  h.textContent = "Effects added";
  box.appendChild(h);
  const ul = document.createElement("ul");
  ul.id = "loop-effects";
  for (const e of rep.effects) {
    const li = document.createElement("li");
    li.textContent = `${e.name} (${e.kind}): ` + Object.entries(e.params).map(([k, v]) => `${k} = ${fmt(v)} ± ${fmt(e.stderr[k], 2)}`).join(", ")
      + (e.evidence.reason ? ` — ${e.evidence.reason}` : "");
    ul.appendChild(li);
  }
  if (!rep.effects.length) ul.innerHTML = "<li>none</li>";
  box.appendChild(ul);
  if (rep.equivalent_explanations.length) {
    const he = document.createElement("h3");
    he.textContent = "Equivalent explanations (these data cannot tell them apart)";
    box.appendChild(he);
    const ule = document.createElement("ul");
    ule.id = "loop-equivalents";
    for (const q of rep.equivalent_explanations) {
      const li = document.createElement("li");
      li.textContent = q.effects.map((e) => `${e.name} (` + Object.entries(e.params).map(([k, v]) => `${k} = ${fmt(v)}`)
        .join(", ") + ")").join(" + ") + ` — held-out RMSE ${fmt(q.heldout_rmse, 3)} N. To tell apart: ${q.tell_apart}`;
      ule.appendChild(li);
    }
    box.appendChild(ule);
  }
  const h2 = document.createElement("h3");
  h2.textContent = "Considered and rejected";
  box.appendChild(h2);
  const ul2 = document.createElement("ul");
  ul2.id = "loop-rejected";
  for (const [k, v] of Object.entries(rep.rejected)) {
    const li = document.createElement("li");
    li.textContent = `${k}: ${v}`;
    ul2.appendChild(li);
  }
  box.appendChild(ul2);
  $("loop-plots").hidden = false;
  $("supply-plots").hidden = true;
  $("supply-report").innerHTML = "";
  plots.showFigure("plot-loop-measured", rep.figures.measured_vs_model);
  plots.showFigure("plot-loop-residuals", rep.figures.residuals);
  plots.showFigure("plot-loop-structure", rep.figures.residual_structure);
  plots.showFigure("plot-loop-diagnostics", rep.figures.diagnostics);
  plots.showFigure("plot-loop-outliers", rep.figures.outliers);
  $("use-model").hidden = false;
  $("loop-html").hidden = false;
  offerJson("report-json", rep);
}

/** The loop's readable HTML report (the server reruns the loop on the same data: it is deterministic). */
async function downloadLoopHtml() {
  $("data-error").textContent = "";
  try {
    const r = await api.raw("api/v1/identified/loop?format=html", {
      method: "POST", headers: { "Content-Type": "application/json" },
      body: JSON.stringify({ geometry: detailedBody().geometry, dataset_id: state.datasetId }) });
    if (!r.ok) throw new Error((await r.json()).detail?.[0]?.msg || r.statusText);
    const a = document.createElement("a");
    a.href = URL.createObjectURL(await r.blob());
    a.download = "loop-report.html";
    a.click();
  } catch (err) { $("data-error").textContent = `The HTML report failed: ${err.message}`; }
}

// A report's download link: its JSON without the figures (they are in the page).
function offerJson(linkId, rep) {
  const a = $(linkId);
  const { figures, ...rest } = rep;
  a.href = URL.createObjectURL(new Blob([JSON.stringify(rest, null, 2)], { type: "application/json" }));
  a.hidden = false;
}

// The supply loop runs as a job: started here, followed every second, cancellable.
let supplyJob = null;
let lastSupplyReport = null;
async function runSupplyLoop() {
  $("supply-report").innerHTML = "";
  $("supply-plots").hidden = true;
  $("use-supply").hidden = true;
  $("supply-json").hidden = true;
  $("run-loop").disabled = true;
  try {
    const v = readForm("identified-form");
    let job = await api.post("api/v1/jobs/supply-loop", { geometry: detailedBody().geometry, dataset_id: state.datasetId,
                                                          identified: { k: v.k, c_m: v.c_m, c_e: v.c_e, c_c: v.c_c } });
    supplyJob = job.id;
    job = await followJob(job, "api/v1/jobs", "supply", $("data-error"), 1000, false);
    if (job.status === "done") { lastSupplyReport = job.result; showSupplyReport(job.result); }
  } catch (err) {
    $("data-error").textContent = err.message;
  } finally {
    supplyJob = null;
    $("run-loop").disabled = false;
  }
}

async function cancelSupplyLoop() { await cancelJob("api/v1/jobs", supplyJob, "supply", $("data-error")); }

// supply-loop parameters on screen: conductances in dm^3/(s bar), volumes in cm^3, times in ms
const SUPPLY_UNITS = { "m^3/(s Pa)": ["dm³/(s bar)", 1e-8], "m^3": ["cm³", 1e-6], s: ["ms", 1e-3],
                       "Pa s/kg": ["kPa s/g", 1e6], "-": ["", 1] };
function supplyUnit(name) {
  if (name.includes(".")) {
    const p = name.split(".")[1];
    return p === "volume" ? "m^3" : p === "conductance" ? "m^3/(s Pa)" : p === "resistance" ? "Pa s/kg"
      : p === "ratio" ? "-" : "s";
  }
  return name.startsWith("conductance") ? "m^3/(s Pa)" : name.startsWith("dead_volume") ? "m^3" : "-";
}
function supplyValue(name, v, se) {
  const [unit, f] = SUPPLY_UNITS[supplyUnit(name)];
  return `${fmt(v / f, 4)}${se === undefined ? "" : ` ± ${se === null ? "?" : fmt(se / f, 2)}`}${unit ? ` ${unit}` : ""}`;
}

function showSupplyReport(rep) {
  const box = $("supply-report");
  box.innerHTML = "";
  $("loop-report").innerHTML = "";
  $("loop-plots").hidden = true;
  const p = document.createElement("p");
  p.className = "conclusion";
  p.textContent = rep.conclusion;
  box.appendChild(p);
  const h = rep.heldout;
  const t = document.createElement("table");
  t.className = "table";
  t.id = "supply-metrics";
  t.innerHTML = "<tr><th>held-out runs</th><th>model</th><th>RMS pressure error [kPa]</th><th>RMS force error [N]</th></tr>";
  for (const [label, pe, fe] of [["baseline", h.before_rmse, h.force_before_rmse], ["final", h.after_rmse, h.force_after_rmse]]) {
    const tr = t.insertRow();
    for (const v of [h.runs.join(", "), label, fmt(pe / 1e3, 3), fmt(fe, 3)]) tr.insertCell().textContent = v;
  }
  const cap = t.createCaption();
  cap.textContent = `Noise floor (what the true model would make): ${fmt(h.noise_floor / 1e3, 3)} kPa; ` +
    `pressure readings' noise ${fmt(h.noise / 1e3, 3)} kPa.`;
  box.appendChild(t);
  const lists = [["Fitted supply parameters", Object.entries(rep.final.params).filter(([n]) => !n.includes("."))
                   .map(([n, v]) => `${n} = ${supplyValue(n, v, rep.final.stderr[n])}`)],
                 ["Supply effects added", rep.effects.map((e) => `${e.name}: ` + Object.entries(e.params)
                   .map(([k, v]) => `${k} = ${supplyValue(`${e.name}.${k}`, v, e.stderr[k])}`).join(", ")
                   + ` (likelihood-ratio p = ${fmt(e.evidence.p_value, 2)})`
                   + (e.evidence.equivalent.length ? `; explains the data as well as ${e.evidence.equivalent.join(", ")}` : ""))],
                 ["Considered and rejected", Object.entries(rep.rejected).map(([k, v]) => `${k}: ${v}`)]];
  if (rep.correction) lists.splice(2, 0, ["Data-driven correction", [rep.correction.label]]);
  for (const [title, items] of lists) {
    const hh = document.createElement("h3");
    hh.textContent = title;
    box.appendChild(hh);
    const ul = document.createElement("ul");
    for (const text of items.length ? items : ["none"]) {
      const li = document.createElement("li");
      li.textContent = text;
      ul.appendChild(li);
    }
    box.appendChild(ul);
  }
  $("supply-plots").hidden = false;
  plots.showFigure("plot-supply-transients", rep.figures.transients);
  plots.showFigure("plot-supply-errors", rep.figures.run_errors);
  $("use-supply").hidden = false;
  offerJson("supply-json", rep);
}

// --- designs --------------------------------------------------------------------------------

function designContent() {
  return {
    // the supply loop's effects travel in results.state.supplyModel (the actuator's schema has none)
    rapid: rapidBody(), chosen_point: state.chosen || undefined, detailed: detailedBody(),
    identified: (({ supply_effects: _inState, ...a }) => a)(actuator()), results: { state }, notes: "",
  };
}

async function refreshDesigns() {
  const body = $("design-list").tBodies[0];
  body.innerHTML = "";
  for (const d of await api.getAll("api/v1/designs")) {
    const tr = body.insertRow();
    tr.insertCell().textContent = d.name;
    tr.insertCell().textContent = new Date(d.updated_at).toLocaleString();
    const cb = document.createElement("input");
    cb.type = "checkbox";
    cb.checked = state.overlays.some((o) => o.id === d.id);
    cb.setAttribute("aria-label", `Overlay ${d.name} on the detailed design plot`);
    cb.addEventListener("change", () => {
      state.overlays = cb.checked ? [...state.overlays, { id: d.id }] : state.overlays.filter((o) => o.id !== d.id);
      saveUrl();
      updateDetailed();
    });
    tr.insertCell().appendChild(cb);
    const cmp = document.createElement("input");
    cmp.type = "checkbox";
    cmp.className = "compare-pick";
    cmp.dataset.id = d.id;
    cmp.checked = state.compare.includes(d.id);
    cmp.setAttribute("aria-label", `Compare ${d.name}`);
    cmp.addEventListener("change", () => {
      state.compare = cmp.checked ? [...state.compare, d.id] : state.compare.filter((id) => id !== d.id);
      saveUrl();
      updateCompare();
    });
    tr.insertCell().appendChild(cmp);
    const cell = tr.insertCell();
    const report = document.createElement("a");
    report.href = `api/v1/designs/${encodeURIComponent(d.id)}/report`;
    report.target = "_blank";
    report.rel = "noopener";
    report.textContent = "Report";
    report.setAttribute("aria-label", `Printable report of ${d.name}`);
    report.addEventListener("click", (e) => {  // with a token the page must be fetched with it
      if (!Object.keys(api.authHeaders()).length) return;
      e.preventDefault();
      openReport(d);
    });
    cell.appendChild(report);
    cell.append(" ");
    for (const [label, fn] of [["Open", () => openDesign(d.id)], ["Rename", () => renameDesign(d)],
                               ["Export", () => exportDesign(d)], ["Delete", () => deleteDesign(d)]]) {
      const b = document.createElement("button");
      b.type = "button";
      b.textContent = label;
      b.setAttribute("aria-label", `${label} ${d.name}`);
      b.addEventListener("click", fn);
      cell.appendChild(b);
    }
  }
}

// --- compare: two to four saved designs side by side ------------------------------------------

const COMPARE_ROWS = [
  // [label, value from a summary, unit, better: "low" | "high" | null]
  ["r_e", (s) => s.geometry.r_e * 1e3, "mm", null], ["r_i", (s) => s.geometry.r_i * 1e3, "mm", null],
  ["r_c", (s) => s.geometry.r_c * 1e3, "mm", null], ["L_fe", (s) => s.geometry.L_fe * 1e3, "mm", null],
  ["L_fc", (s) => s.geometry.L_fc * 1e3, "mm", null],
  ["outer diameter", (s) => (s.envelope ? s.envelope.outer_diameter * 1e3 : null), "mm", "low"],
  ["length L_max", (s) => (s.envelope ? s.envelope.length * 1e3 : null), "mm", "low"],
  ["tensile stroke (ideal)", (s) => s.stroke * 1e3, "mm", "high"],
  ["requirement pressure", (s) => (s.forces ? fromSI(s.forces.pressure, "pressure") : null), "pressure", null],
  ["smallest pull over the stroke", (s) => (s.forces ? s.forces.min_tensile : null), "N", "high"],
  ["smallest push over the stroke", (s) => (s.forces ? s.forces.min_compressive : null), "N", "high"],
  ["t99 tension", (s) => ms(s.steps && s.steps.t99.tension), "ms", "low"],
  ["t99 compression A", (s) => ms(s.steps && s.steps.t99.compression_a), "ms", "low"],
  ["t99 compression B", (s) => ms(s.steps && s.steps.t99.compression_b), "ms", "low"],
  ["requirements, ideal model", (s) => verdict(s.check), "", null],
  ["requirements, identified model", (s) => verdict(s.check_identified), "", null],
  ["warnings", (s) => s.warnings.length, "", "low"],
];

function ms(t) { return t === null || t === undefined ? null : t * 1e3; }
function verdict(check) { return check ? (check.pass ? "pass" : `FAIL: ${check.criteria.filter((c) => !c.passed).map((c) => c.name).join(", ")}`) : "no requirements"; }

let compareRun = 0;  // the latest updateCompare: an older one still waiting on the server gives way to it

async function updateCompare() {
  const run = ++compareRun;
  const box = $("compare");
  const table = $("compare-table");
  const ids = [...state.compare];
  $("compare-message").textContent = "";
  table.innerHTML = "";
  if (ids.length < 2 || ids.length > 4) {
    box.dataset.count = String(ids.length);
    $("compare-message").textContent = ids.length > 4 ? "Compare at most four designs: untick some."
      : "Tick two to four designs to compare them.";
    Plotly.purge($("plot-compare"));
    return;
  }
  let summaries;
  try {
    summaries = await Promise.all(ids.map((id) => api.get(`api/v1/designs/${encodeURIComponent(id)}/summary`)));
  } catch (err) {
    if (run === compareRun) $("compare-message").textContent = `The comparison failed: ${inUserUnits(err.message)}`;
    return;
  }
  if (run !== compareRun) return;
  table.innerHTML = "";
  const head = table.createTHead().insertRow();
  for (const h of ["", ...summaries.map((s) => s.name)]) {
    const th = document.createElement("th");
    th.textContent = h;  // a name is text, never markup
    th.scope = "col";
    head.appendChild(th);
  }
  const body = table.createTBody();
  for (const [label, get, unit, better] of COMPARE_ROWS) {
    const tr = body.insertRow();
    const th = document.createElement("th");
    th.scope = "row";
    th.textContent = unit && unit !== "pressure" ? `${label} [${unit}]` : unit ? `${label} [${getPressureUnit()}]` : label;
    tr.appendChild(th);
    const values = summaries.map(get);
    const numbers = values.filter((v) => typeof v === "number" && Number.isFinite(v));
    const best = better && numbers.length > 1 ? (better === "low" ? Math.min(...numbers) : Math.max(...numbers)) : null;
    values.forEach((v) => {
      const td = tr.insertCell();
      td.textContent = typeof v === "number" ? fmt(v, 4) : v === null || v === undefined ? "–" : String(v);
      if (typeof v === "number" && best !== null && v === best && numbers.some((x) => x !== best)) {
        td.classList.add("best");
        td.setAttribute("aria-label", `${td.textContent}, best`);
      }
    });
    tr.dataset.row = label;
  }
  box.dataset.count = String(ids.length);
  const curves = await Promise.all(summaries.map(async (s) => ({
    name: s.name,
    out: await api.post("api/v1/detailed/characteristics", { geometry: s.geometry,
                                                               pressures: [s.forces ? s.forces.pressure : 150e3] }),
  })));
  if (run !== compareRun) return;
  await plots.compareCurves("plot-compare", curves);
  timing.lastRender.compare = performance.now();
}

/** A design's report when the server needs a token: fetched with it and opened from memory, its
 * links resolved against this server. */
async function openReport(d) {
  const win = window.open("", "_blank");
  try {
    const r = await api.raw(`api/v1/designs/${encodeURIComponent(d.id)}/report`);
    if (!r.ok) throw new Error(`${r.status} ${r.statusText}`);
    const page = (await r.text()).replace("<head>", `<head><base href="${location.origin}/">`);
    win.location = URL.createObjectURL(new Blob([page], { type: "text/html" }));
  } catch (err) {
    if (win) win.close();
    $("design-error").textContent = `The report failed: ${err.message}`;
  }
}

async function saveDesign() {
  $("design-error").textContent = "";
  try {
    const d = await api.post("api/v1/designs", { name: $("design-name").value, content: designContent() });
    setOpenedDesign(d);
    status(`Saved “${d.name}”.`);
    await refreshDesigns();
  } catch (err) { $("design-error").textContent = err.message; }
}

async function openDesign(id) {
  const d = await api.get(`api/v1/designs/${id}`);
  const saved = d.content.results && d.content.results.state;
  if (saved) Object.assign(state, saved);
  applyState();
  setOpenedDesign(d);
  status(`Opened “${d.name}”.`);
  await updateAll();
}

async function renameDesign(d) {
  const name = prompt("New name", d.name);
  if (!name) return;
  const full = await api.get(`api/v1/designs/${d.id}`);
  try {
    await api.put(`api/v1/designs/${d.id}`, { name, content: full.content, version: full.version });
  } catch (err) { $("design-error").textContent = err.message; }
  await refreshDesigns();
}

async function deleteDesign(d) {
  if (!confirm(`Delete “${d.name}”?`)) return;
  await api.del(`api/v1/designs/${d.id}`);
  if (openedDesign && openedDesign.id === d.id) setOpenedDesign(null);
  state.overlays = state.overlays.filter((o) => o.id !== d.id);
  state.compare = state.compare.filter((id) => id !== d.id);
  await refreshDesigns();
  await updateCompare();
}

async function exportDesign(d) {
  const r = await api.raw(`api/v1/designs/${d.id}/export`);
  const a = document.createElement("a");
  a.href = URL.createObjectURL(await r.blob());
  a.download = `${d.name}.bifac3.json`;
  a.click();
}

async function importDesign(file) {
  $("design-error").textContent = "";
  try {
    await api.post("api/v1/designs/import", JSON.parse(await file.text()));
    await refreshDesigns();
  } catch (err) { $("design-error").textContent = `${file.name}: ${err.message}`; }
}

async function loadPreset() {
  const p = await api.get("api/v1/presets/prototype");
  writeForm("detailed-form", { ...p.geometry });
  writeForm("identified-form", { ...p.identified, ...p.supply });
  state.effects = [];
  await updateAll();
}

// --- wiring ---------------------------------------------------------------------------------

function selectTab(name) {
  state.tab = name;
  for (const t of TABS) {
    $(`tab-${t}`).setAttribute("aria-selected", String(t === name));
    $(`tab-${t}`).tabIndex = t === name ? 0 : -1;
    $(`panel-${t}`).hidden = t !== name;
  }
  saveUrl();
  window.dispatchEvent(new Event("resize"));
  if (name === "identified" && identifiedGeometry !== JSON.stringify(detailedBody().geometry)) updateIdentified();
}

function debounce(fn, ms) {
  let h;
  return (...a) => { clearTimeout(h); h = setTimeout(() => fn(...a), ms); };
}

function applyState() {
  $("pressure-unit").value = state.unit;
  setPressureUnit(state.unit);
  for (const el of document.querySelectorAll("[data-pressure-unit]")) el.textContent = `[${state.unit}]`;
  writeForm("rapid-form", state.rapid);
  writeForm("detailed-form", state.detailed);
  writeForm("identified-form", state.identified);
  writeForm("load-form", state.load);
  selectTab(state.tab);
}

async function updateAll() {
  await Promise.all([updateRapid(), updateDetailed(), updateIdentified()]);
}

async function main() {
  await loadUnits(api.raw);
  const restored = loadUrl();
  if (!restored) {
    state.rapid = readForm("rapid-form");
    state.detailed = readForm("detailed-form");
    state.identified = readForm("identified-form");
    state.load = readForm("load-form");
  }
  applyState();
  for (const t of TABS) {
    $(`tab-${t}`).addEventListener("click", () => selectTab(t));
    $(`tab-${t}`).addEventListener("keydown", (e) => {
      const i = TABS.indexOf(t);
      if (e.key === "ArrowRight" || e.key === "ArrowLeft") {
        const next = TABS[(i + (e.key === "ArrowRight" ? 1 : TABS.length - 1)) % TABS.length];
        selectTab(next);
        $(`tab-${next}`).focus();
      }
    });
  }
  const mark = () => { timing.lastInputAt = performance.now(); };
  $("rapid-form").addEventListener("input", () => { mark(); debouncedRapid(); });
  $("rapid-form").addEventListener("input", () => { state.chosen = null; }, { capture: true });
  $("detailed-form").addEventListener("input", () => { mark(); debouncedDetailed(); });
  $("identified-form").addEventListener("input", () => { mark(); debouncedIdentified(); });
  $("load-run").addEventListener("click", runLoad);
  $("load-L0").addEventListener("input", () => { state.loadL0Auto = false; });
  $("choose-point").addEventListener("click", () => {  // the keyboard's way to pick a point of the region
    clearErrors("choose-form");
    const v = readForm("choose-form");
    if (!(v.r > 0) || !(v.L_f > 0)) { $("err-choose-r").textContent = "give a positive r and L_f"; return; }
    state.chosen = { r: v.r, L_f: v.L_f };
    updateRapid();
  });
  $("pressure-unit").addEventListener("change", () => {
    state.rapid = readForm("rapid-form"); state.detailed = readForm("detailed-form");
    state.identified = readForm("identified-form"); state.load = readForm("load-form");
    state.unit = $("pressure-unit").value;
    applyState();
    updateAll();
  });
  $("copy-link").addEventListener("click", async () => {
    saveUrl();
    try { await navigator.clipboard.writeText(location.href); status("Link copied."); }
    catch { status(`Link: ${location.href}`); }
  });
  $("rapid-to-detailed").addEventListener("click", () => {
    const p = shownPoint;
    if (!p) return;
    // the starting geometry the rapid stage checked, at the requirement's supply pressure
    writeForm("detailed-form", { ...p.geometry, pressures: [rapidBody().supply_pressure] });
    selectTab("detailed");
    updateDetailed();
  });
  $("csv-file").addEventListener("change", (e) => e.target.files[0] && uploadFile(e.target.files[0]));
  const dz = $("drop-zone");
  dz.addEventListener("dragover", (e) => { e.preventDefault(); dz.classList.add("over"); });
  dz.addEventListener("dragleave", () => dz.classList.remove("over"));
  dz.addEventListener("drop", (e) => { e.preventDefault(); dz.classList.remove("over"); if (e.dataTransfer.files[0]) uploadFile(e.dataTransfer.files[0]); });
  $("run-loop").addEventListener("click", runLoop);
  $("use-model").addEventListener("click", () => {
    if (!lastReport) return;
    state.effects = lastReport.model.effects;
    writeForm("identified-form", lastReport.model.identified);
    selectTab("identified");
    updateIdentified();
  });
  $("supply-cancel").addEventListener("click", cancelSupplyLoop);
  $("loop-cancel").addEventListener("click", cancelLoop);
  $("run-study").addEventListener("click", runStudy);
  $("study-kind").addEventListener("change", showStudyKind);
  $("study-use_loop").addEventListener("change", (e) => { $("study-tol_k").disabled = e.target.checked; });
  for (const id of ["study-obj_x", "study-obj_y"]) {
    for (const [value, label] of Object.entries(OBJECTIVES)) $(id).add(new Option(label, value));
  }
  $("study-obj_y").value = "t99";
  showStudyKind();
  $("study-cancel").addEventListener("click", cancelStudy);
  $("use-supply").addEventListener("click", () => {
    if (!lastSupplyReport) return;
    state.supplyModel = lastSupplyReport.model;
    selectTab("identified");
    updateIdentified();
  });
  $("design-save").addEventListener("click", saveDesign);
  $("load-preset").addEventListener("click", loadPreset);
  $("design-import").addEventListener("change", (e) => e.target.files[0] && importDesign(e.target.files[0]));
  plots.installTools();
  plots.followTheme();
  installHelp();
  $("show-help").addEventListener("click", () => {
    const on = document.body.classList.toggle("show-help");
    $("show-help").setAttribute("aria-pressed", String(on));
  });
  $("loop-html").addEventListener("click", downloadLoopHtml);
  await Promise.all([updateAll(), refreshDatasets(), refreshDesigns().then(updateCompare), runLoad()]);
  timing.firstPlotAt = performance.now();
  status("Ready.");
  document.body.dataset.ready = "1";
}

const debouncedRapid = debounce(updateRapid, 30);
const debouncedDetailed = debounce(updateDetailed, 30);
const debouncedIdentified = debounce(updateIdentified, 60);

main().catch((err) => { status(`The dashboard could not start: ${err.message}`); });
